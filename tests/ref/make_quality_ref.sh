#!/usr/bin/env bash
# Regenerates tests/ref/quality_box_grasps.csv (the first 1,000 antipodal box
# grasps of ../shared/peers/make_inputs.py) and quality_box_eps_soft.csv (their
# Ferrari-Canny epsilon by ../shared/peers/quality.py: scipy ConvexHull/Qhull,
# soft contacts, mu 0.5, 8 edges, torsion 0.005 m, rho from the box mesh).
# Needs the peer venv (PY, default /tmp/peersvenv/bin/python). Run from the root.
set -euo pipefail
PY=${PY:-/tmp/peersvenv/bin/python}
work=$(mktemp -d)
cp -r ../shared/peers/. "$work/"
(cd "$work" && "$PY" make_inputs.py inputs > /dev/null)
head -1001 "$work/inputs/grasps_box.csv" > tests/ref/quality_box_grasps.csv
"$PY" "$work/quality.py" tests/ref/quality_box_grasps.csv --mesh "$work/inputs/box.obj" \
    --save-eps tests/ref/quality_box_eps_soft.csv
rm -rf "$work"
