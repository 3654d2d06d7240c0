#!/usr/bin/env bash
# The 1,000-mesh corpus of issue 22: pybullet 3.2.7's random_urdfs (zlib
# licence), extracted from the PyPI wheel. The meshes are not committed.
#   tools/make_pybullet_corpus.sh OUT_DIR [PIP]
# then e.g. `aerograsp graspgen OUT_DIR --resolution 0.002 --db grasp-db --json`.
set -euo pipefail
out="${1:?usage: $0 OUT_DIR [PIP]}"
pip="${2:-pip}"
tmp="$(mktemp -d)"
trap 'rm -rf "$tmp"' EXIT
"$pip" download --quiet --no-deps --disable-pip-version-check pybullet==3.2.7 -d "$tmp"
wheel="$(ls "$tmp"/pybullet-3.2.7-*.whl | head -n 1)"
mkdir -p "$out"
python3 - "$wheel" "$out" <<'PY'
# Each OBJ is written with its URDF's mesh scale applied (the files are in
# units of about 1/0.015 of a metre; the objects are a few cm), vertices
# only: the rest of each line is kept as it is.
import re, sys, zipfile, pathlib
src, out = sys.argv[1], pathlib.Path(sys.argv[2])
z = zipfile.ZipFile(src)
n = 0
for m in sorted(z.namelist()):
    if "/random_urdfs/" not in m or not m.endswith(".obj"):
        continue
    urdf = z.read(m[:-4] + ".urdf").decode()
    sx, sy, sz = (float(v) for v in re.search(r'scale="([^"]+)"', urdf).group(1).split())
    lines = []
    for line in z.read(m).decode().splitlines():
        if line.startswith("v "):
            x, y, zz = (float(v) for v in line.split()[1:4])
            line = f"v {x * sx:.9g} {y * sy:.9g} {zz * sz:.9g}"
        lines.append(line)
    p = out / pathlib.Path(m).relative_to(pathlib.Path(m).parents[2])
    p.parent.mkdir(parents=True, exist_ok=True)
    p.write_text("\n".join(lines) + "\n")
    n += 1
print(f"{n} meshes in {out}")
PY
