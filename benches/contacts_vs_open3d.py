#!/usr/bin/env python3
"""Contacts side by side (issue 20, item 1): `aerograsp graspgen --json` end to
end (load, weld, cast, pairs, DB write; a cache miss every time) against Open3D
RaycastingScene.list_intersections (all hits, all cores) on exactly the rays
graspgen casts (`--export-rays`), for every mesh in datasets/ at each spacing.
Runs alternate between the two sides and the minimum of the repeats is kept,
so other load on the machine affects both alike. Prints one row per mesh and
spacing: our rays/s, Open3D's, the ratio, and Open3D's first-hit cast_rays
(an easier question) for the stretch goal.

    PY=/tmp/peersvenv/bin/python   # open3d-cpu 0.20.0 (../shared/peers/README.md)
    $PY benches/contacts_vs_open3d.py [--binary target/release/aerograsp]
        [--spacings 0.0005,0.001,0.002] [--repeat 5] [--json OUT.json]

Run from the repository root.
"""
import argparse
import glob
import json
import os
import subprocess
import tempfile
import time

import numpy as np
import open3d as o3d


def load_mesh(path):
    m = o3d.io.read_triangle_mesh(path)
    return o3d.t.geometry.TriangleMesh.from_legacy(m)


def ours(binary, mesh, spacing, work, rays_csv=None):
    db = tempfile.mkdtemp(dir=work)  # a fresh directory: a cache miss
    cmd = [binary, "graspgen", mesh, "--db", db, "--resolution", str(spacing), "--json"]
    if rays_csv:
        cmd += ["--export-rays", rays_csv]
    t0 = time.perf_counter()
    out = subprocess.run(cmd, check=True, capture_output=True, text=True).stdout
    wall = time.perf_counter() - t0
    d = json.loads(out)
    return d, wall


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--binary", default=os.environ.get("CARGO_TARGET_DIR", "target") + "/release/aerograsp")
    ap.add_argument("--spacings", default="0.0005,0.001,0.002")
    ap.add_argument("--repeat", type=int, default=5)
    ap.add_argument("--json")
    a = ap.parse_args()
    meshes = sorted(glob.glob("datasets/ycb_*.stl") + glob.glob("datasets/ycb_*.ply"))
    rows = []
    print(f"{'mesh':34} {'mm':>4} {'rays':>9} {'ours Mray/s':>11} {'o3d all-hits':>12} "
          f"{'ratio':>6} {'o3d first-hit':>13} {'hits ours/o3d':>15}")
    with tempfile.TemporaryDirectory() as work:
        for mesh in meshes:
            tm = load_mesh(mesh)
            scene = o3d.t.geometry.RaycastingScene()
            scene.add_triangles(tm)
            for s in [float(x) for x in a.spacings.split(",")]:
                csv = os.path.join(work, "rays.csv")
                d, _ = ours(a.binary, mesh, s, work, csv)
                r = np.loadtxt(csv, delimiter=",", skiprows=1, dtype=np.float32)
                rays = o3d.core.Tensor(r[:, :6])
                best_ours, best_all, best_first = float("inf"), float("inf"), float("inf")
                hits_o3d = None
                for _ in range(a.repeat):
                    d, _ = ours(a.binary, mesh, s, work)
                    best_ours = min(best_ours, d["seconds"])
                    t0 = time.perf_counter()
                    li = scene.list_intersections(rays, nthreads=0)
                    best_all = min(best_all, time.perf_counter() - t0)
                    hits_o3d = int(li["t_hit"].shape[0])
                    t0 = time.perf_counter()
                    scene.cast_rays(rays, nthreads=0)
                    best_first = min(best_first, time.perf_counter() - t0)
                n = d["rays"]
                row = {
                    "mesh": os.path.basename(mesh), "spacing_m": s, "rays": n,
                    "ours_s": best_ours, "ours_rays_per_s": n / best_ours,
                    "open3d_list_intersections_s": best_all,
                    "open3d_rays_per_s": n / best_all,
                    "open3d_cast_rays_s": best_first,
                    "ratio": best_all / best_ours,
                    "ratio_first_hit": best_first / best_ours,
                    "hits_ours": d["hits"], "hits_open3d": hits_o3d,
                }
                rows.append(row)
                print(f"{row['mesh'][:34]:34} {s*1e3:4.1f} {n:9d} {n/best_ours/1e6:11.2f} "
                      f"{n/best_all/1e6:12.2f} {row['ratio']:6.2f} {n/best_first/1e6:13.2f} "
                      f"{d['hits']:>7d}/{hits_o3d:<7d}", flush=True)
    if a.json:
        with open(a.json, "w") as f:
            json.dump(rows, f, indent=1)


if __name__ == "__main__":
    main()
