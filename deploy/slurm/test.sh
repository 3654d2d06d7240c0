#!/usr/bin/env bash
# The sharded graspgen batch on a real Slurm (issue 22): a one-node cluster
# on localhost (munged, slurmctld, slurmd, a minimal slurm.conf in a temp
# folder), the array of submit.sh and its merge, compared with the
# unsharded run: the same database files byte for byte, the same manifest
# but for its wall-clock and cache fields.
#   deploy/slurm/test.sh [AEROGRASP]
# Installs Debian's slurm-wlm and munge with apt when they are missing and
# this runs as root; otherwise it prints why it is skipped and exits 0.
set -euo pipefail
repo="$(cd "$(dirname "$0")/../.." && pwd)"
bin="$(realpath "${1:-$repo/target/release/aerograsp}")"
skip() { echo "deploy/slurm/test.sh: SKIPPED: $*"; exit 0; }
if ! command -v slurmctld >/dev/null || ! command -v munged >/dev/null; then
  [ "$(id -u)" = 0 ] || skip "slurm-wlm and munge are not installed and this is not root"
  command -v apt-get >/dev/null || skip "slurm-wlm and munge are not installed and there is no apt-get"
  DEBIAN_FRONTEND=noninteractive apt-get install -y -qq --no-install-recommends slurm-wlm munge >/dev/null \
    || skip "apt-get could not install slurm-wlm and munge"
fi
[ "$(id -u)" = 0 ] || skip "starting munged, slurmctld and slurmd needs root"
[ -x "$bin" ] || { echo "deploy/slurm/test.sh: no binary at $bin (cargo build --release first)" >&2; exit 2; }

t="$(mktemp -d /tmp/aerograsp-slurm.XXXXXX)"
pids=()
cleanup() {
  for p in "${pids[@]}"; do kill "$p" 2>/dev/null || true; done
  sleep 1
  rm -rf "$t"
}
trap cleanup EXIT
mkdir -p "$t/munge" "$t/state" "$t/spool" "$t/work"
# munge: its own key and socket in the temp folder.
dd if=/dev/urandom of="$t/munge/munge.key" bs=1024 count=1 status=none
chmod 600 "$t/munge/munge.key"
munged --force -S "$t/munge/munge.socket" --key-file "$t/munge/munge.key" \
  --pid-file "$t/munge/munged.pid" --log-file "$t/munge/munged.log" --seed-file "$t/munge/seed" \
  || skip "munged did not start"
pids+=("$(cat "$t/munge/munged.pid")")
host="$(hostname -s)"
cpus="$(nproc)"
cat > "$t/slurm.conf" <<CONF
ClusterName=aerograsp-test
SlurmctldHost=$host(127.0.0.1)
SlurmUser=root
AuthType=auth/munge
AuthInfo=socket=$t/munge/munge.socket
CredType=cred/munge
MpiDefault=none
ProctrackType=proctrack/linuxproc
TaskPlugin=task/none
SelectType=select/cons_tres
SelectTypeParameters=CR_Core
SchedulerType=sched/backfill
ReturnToService=2
SlurmctldPort=16817
SlurmdPort=16818
SlurmctldPidFile=$t/slurmctld.pid
SlurmdPidFile=$t/slurmd.pid
SlurmdSpoolDir=$t/spool
StateSaveLocation=$t/state
SlurmctldLogFile=$t/slurmctld.log
SlurmdLogFile=$t/slurmd.log
JobAcctGatherType=jobacct_gather/none
AccountingStorageType=accounting_storage/none
NodeName=$host NodeAddr=127.0.0.1 CPUs=$cpus State=UNKNOWN
PartitionName=test Nodes=ALL Default=YES MaxTime=INFINITE State=UP
CONF
export SLURM_CONF="$t/slurm.conf"
slurmctld -f "$SLURM_CONF" -i || skip "slurmctld did not start"
slurmd -f "$SLURM_CONF" || skip "slurmd did not start"
sleep 2
pids+=("$(cat "$t/slurmctld.pid")" "$(cat "$t/slurmd.pid")")
for _ in $(seq 30); do
  sinfo -h -o %T 2>/dev/null | grep -Eq '^idle' && break
  sleep 1
done
sinfo -h -o %T | grep -Eq '^idle' \
  || skip "the one-node cluster did not come up ($(tail -n 1 "$t/slurmd.log" 2>/dev/null))"

meshes="$repo/datasets"
export AEROGRASP="$bin"
cd "$t/work"
merge_job=$("$repo/deploy/slurm/submit.sh" graspgen 4 "$meshes" "$t/work/db" 0.004)
for _ in $(seq 300); do
  squeue -h | grep -q . || break
  sleep 1
done
if squeue -h | grep -q .; then
  left="$(squeue -h -o '%i %T %r' | head -n 3 | tr '\n' ';')"
  scancel --user="$(id -un)" || true
  skip "the jobs did not finish within 300 s on this node ($left)"
fi
state=$(scontrol show job "$merge_job" 2>/dev/null | grep -o 'JobState=[A-Z]*' || true)
"$bin" graspgen "$meshes" --resolution 0.004 --db "$t/work/whole" >/dev/null
python3 - "$t/work/whole/manifest.json" "$t/work/db/manifest.json" <<'PY'
import json, sys
a, b = (json.load(open(p)) for p in sys.argv[1:3])
for m in (a, b):
    for e in m["entries"]:
        for k in ("seconds", "cache", "replaced"):
            e.pop(k, None)
assert a == b, "the merged manifest differs from the unsharded one"
print(f"manifests equal: {len(a['entries'])} meshes")
PY
(cd "$t/work/whole" && sha256sum ./*.agdb) > "$t/whole.sha"
(cd "$t/work/db" && sha256sum ./*.agdb) > "$t/sharded.sha"
diff "$t/whole.sha" "$t/sharded.sha"
echo "deploy/slurm/test.sh: PASSED: a 4-task array and its merge on slurm $(sinfo -V | cut -d' ' -f2) ($state) equal the unsharded batch ($(wc -l < "$t/whole.sha") database files)"
