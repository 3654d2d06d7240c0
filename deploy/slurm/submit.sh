#!/usr/bin/env bash
# Submit a sharded run and its merge (issue 22).
#   deploy/slurm/submit.sh graspgen N MESHES DB [RESOLUTION]
#   deploy/slurm/submit.sh fly N SCENARIO RUNS OUT [VISION]
# Prints the merge job's id. AEROGRASP names the binary (default: PATH).
set -euo pipefail
here="$(cd "$(dirname "$0")" && pwd)"
kind="${1:?graspgen or fly}"; n="${2:?number of shards}"; shift 2
case "$kind" in
  graspgen)
    export MESHES="${1:?MESHES}" DB="${2:?DB}" RESOLUTION="${3:-0.002}"
    mkdir -p "$DB"
    array=$(sbatch --parsable --array=0-$((n - 1)) --export=ALL "$here/graspgen-array.sbatch")
    REPORTS="$DB/manifest-*-of-$n.json" MERGED="$DB/manifest.json" \
      sbatch --parsable --dependency=afterany:"$array" --export=ALL "$here/merge.sbatch"
    ;;
  fly)
    export SCENARIO="${1:?SCENARIO}" RUNS="${2:?RUNS}" OUT="${3:?OUT}" VISION="${4:-}"
    mkdir -p "$OUT"
    array=$(sbatch --parsable --array=0-$((n - 1)) --export=ALL "$here/fly-array.sbatch")
    REPORTS="$OUT/part-*.json" MERGED="$OUT/report.json" \
      sbatch --parsable --dependency=afterany:"$array" --export=ALL "$here/merge.sbatch"
    ;;
  *) echo "submit.sh: unknown kind $kind (graspgen or fly)" >&2; exit 2 ;;
esac
