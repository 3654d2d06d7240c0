#!/usr/bin/env python3
"""Regenerates tests/ref/quality_dual_grasps.csv: dual grasps (4 soft
contacts, 64 wrenches) of two real YCB meshes as `aerograsp rank --json`
lists them, with their Ferrari-Canny Q1 and gravity margin computed by
Qhull (scipy.spatial.ConvexHull) on the wrenches of
../shared/peers/quality.py (its own numpy wrench model, not ours).

    PY=/tmp/qhullvenv/bin/python   # numpy + scipy from PyPI
    $PY tests/ref/make_dual_quality_ref.py [AEROGRASP_BINARY]

Run from the repository root. Columns: object, the centre of mass and
torque scale of the contact model (body frame), friction, torsion, cone
edges, the gravity direction (body frame), then four contacts (point,
inward normal), then Qhull's Q1 and the exit distance of the ray from the
origin along the wrench opposing gravity ([-g; 0]).
"""
import csv
import json
import os
import subprocess
import sys
import tempfile

import numpy as np
from scipy.spatial import ConvexHull

sys.path.insert(0, os.path.join("..", "shared", "peers"))
from quality import wrenches  # noqa: E402  (the peer's wrench model)

CASES = [
    ("ycb_052_extra_large_clamp", "datasets/ycb_052_extra_large_clamp.stl", "6dof"),
    ("ycb_033_spatula", "datasets/ycb_033_spatula.stl", "6dof"),
    ("ycb_051_large_clamp", "datasets/ycb_051_large_clamp.stl", "6dof"),
]
POSE = "0.25,0,-0.25,0,0,0,1"  # identity rotation: gravity is -z in body and object


def qhull(W, d):
    h = ConvexHull(W)
    n, off = h.equations[:, :-1], h.equations[:, -1]
    if not np.all(off < 0):
        return 0.0, 0.0
    c = n @ d
    t = np.min(-off[c > 0] / c[c > 0])
    return float(-off.max()), float(t)


def main():
    binary = sys.argv[1] if len(sys.argv) > 1 else "target/release/aerograsp"
    rows = []
    with tempfile.TemporaryDirectory() as db:
        for name, mesh, arms in CASES:
            out = subprocess.run(
                [binary, "rank", "--mesh", mesh, "--arms", arms, "--object-pose", POSE,
                 "--db-dir", db, "--top", "100", "--json"],
                check=True, capture_output=True, text=True).stdout
            d = json.loads(out)
            cm = d["contact_model"]
            center = np.array(cm["center_of_mass_in_body"])
            rho, mu = cm["torque_scale"], cm["friction"]
            torsion, edges = cm["torsion"], cm["cone_edges"]
            g = np.array([0.0, 0.0, -1.0])
            for gr in d["grasps"]:
                cs = [c for arm in gr["arms"] for c in arm["contacts"]]
                P = np.array([[c["point_in_body"] for c in cs]])
                N = np.array([[c["normal_in_body"] for c in cs]])
                N /= np.linalg.norm(N, axis=2, keepdims=True)
                W = wrenches(P, N, center, rho, mu, edges, "soft", torsion)[0]
                eps, margin = qhull(W, np.concatenate([-g, np.zeros(3)]))
                rows.append([name, *center, rho, mu, torsion, edges, *g,
                             *np.concatenate([np.concatenate([p, n]) for p, n in zip(P[0], N[0])]),
                             eps, margin])
    with open("tests/ref/quality_dual_grasps.csv", "w", newline="") as f:
        w = csv.writer(f, lineterminator="\n")
        w.writerow(["object", "cx", "cy", "cz", "rho", "mu", "torsion", "edges", "gx", "gy", "gz"]
                   + [f"{k}{i}" for i in range(4) for k in ("px", "py", "pz", "nx", "ny", "nz")]
                   + ["qhull_eps", "qhull_gravity_margin"])
        for r in rows:
            w.writerow([r[0]] + [repr(float(x)) for x in r[1:]])
    print(f"{len(rows)} dual grasps")


if __name__ == "__main__":
    main()
