#!/usr/bin/env bash
# Regenerates tests/ref/peer_raycast_counts.json: hit counts of Embree
# (trimesh+embreex) and Open3D (list_intersections) on exactly the rays that
# `aerograsp graspgen --export-rays` casts, for every mesh of shared/data.
# Needs the peer venv of ../shared/peers/README.md (PY, default /tmp/peersvenv/bin/python).
# Run from the project root: bash tests/ref/make_peer_raycast.sh
set -euo pipefail
PY=${PY:-/tmp/peersvenv/bin/python}
RES=${RES:-0.002}
work=$(mktemp -d)
cargo build --release --quiet
for m in ../shared/data/meshes/*.stl ../shared/data/meshes/*.ply; do
  b=$(basename "$m"); b=${b%.*}
  ./target/release/aerograsp graspgen "$m" --db "$work/db" --resolution "$RES" \
      --export-rays "$work/$b.csv" --json > "$work/$b.ours.json"
  "$PY" ../shared/peers/raycast.py "$m" --rays "$work/$b.csv" --repeat 1 --native-max 2000 \
      --out "$work/$b.peer.jsonl" 2> /dev/null
done
"$PY" - "$work" "$RES" > tests/ref/peer_raycast_counts.json <<'PYEOF'
import json, os, sys
work, res = sys.argv[1], float(sys.argv[2])
out = {"resolution": res, "box": "aabb", "source": "shared/peers/raycast.py --rays (our rays)", "meshes": {}}
for f in sorted(os.listdir(work)):
    if not f.endswith(".peer.jsonl"):
        continue
    name = f[: -len(".peer.jsonl")]
    rec = {}
    for line in open(os.path.join(work, f)):
        r = json.loads(line)
        impl = r.get("impl", "")
        if impl == "trimesh+embreex all-hits":
            rec["embree"] = {"rays": r["rays"], "rays_hit": r["rays_hit"], "total_hits": r["total_hits"]}
        if impl.startswith("open3d list_intersections") and r.get("threads") == 1:
            rec["open3d"] = {"rays": r["rays"], "rays_hit": r["rays_hit"], "total_hits": r["total_hits"]}
    out["meshes"][name] = rec
print(json.dumps(out, indent=1, sort_keys=True))
PYEOF
rm -rf "$work"
