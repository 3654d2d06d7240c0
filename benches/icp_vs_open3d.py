#!/usr/bin/env python3
"""ICP side by side (issue 20, item 2): `aerograsp icp SCENE MODEL --json`
against Open3D's legacy point-to-plane `registration_icp` on the peer
harness's clouds (`../shared/peers/icp_clouds.py`: a 20,000-point model with
normals; a scene of 16,000 visible-side points, 2 mm noise, plus 4,000
outliers, 8 degrees and 10 mm off; source = scene, target = model, init =
identity, distance 15 mm, at most 50 iterations).

For each object, runs alternate between the two sides and the minimum of
the repeats is kept, so other load on the machine affects both alike:

- single shot: our `seconds` (the search structure over the target built
  in the call, then the registration; median of `--inner` calls in one
  process) against Open3D's call, which builds its k-d tree inside;
- prepared: our `register_s` with `--grid-voxel 0.0015` (the registration
  alone against a prepared closest-point grid; the issue's goal 3 ms), and
  `register_s` against the cell index for comparison;
- the errors of each side against `T_model_from_scene`.

    PY=/tmp/peersvenv/bin/python   # open3d-cpu 0.20.0 (../shared/peers/README.md)
    $PY ../shared/peers/icp_clouds.py MESH 20000 DIR/NAME_model_20000.ply \\
        DIR/NAME_scene_20000.ply DIR/NAME_truth_20000.json      # once per object
    $PY benches/icp_vs_open3d.py DIR [--binary target/release/aerograsp]
        [--repeat 5] [--inner 5] [--json OUT.json]

Run from the repository root.
"""
import argparse
import glob
import json
import os
import subprocess
import time

import numpy as np
import open3d as o3d


def pose_error(T, T_true):
    dt = float(np.linalg.norm(T[:3, 3] - T_true[:3, 3]))
    R = T[:3, :3].T @ T_true[:3, :3]
    dr = float(np.degrees(np.arccos(np.clip((np.trace(R) - 1) / 2, -1, 1))))
    return dt * 1e3, dr


def ours(binary, scene, model, inner, extra=()):
    cmd = [binary, "icp", scene, model, "--json", "--repeat", str(inner), *extra]
    d = json.loads(subprocess.run(cmd, check=True, capture_output=True, text=True).stdout)
    # Builds before `register_s`: the difference of the two medians.
    d.setdefault("register_s", d["seconds"] - d["prep_s"])
    return d


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("clouds", help="directory of NAME_{model,scene}_N.ply and NAME_truth_N.json")
    ap.add_argument("--binary", default=os.environ.get("CARGO_TARGET_DIR", "target") + "/release/aerograsp")
    ap.add_argument("--repeat", type=int, default=5)
    ap.add_argument("--inner", type=int, default=5)
    ap.add_argument("--json")
    a = ap.parse_args()
    o3d.utility.set_verbosity_level(o3d.utility.VerbosityLevel.Error)
    reg = o3d.pipelines.registration
    crit = reg.ICPConvergenceCriteria(relative_fitness=1e-6, relative_rmse=1e-6, max_iteration=50)
    rows = []
    print(f"{'object':10} {'ours single ms':>14} {'open3d ms':>9} {'ratio':>6} "
          f"{'prepared grid ms':>16} {'prepared cells ms':>17} "
          f"{'ours t mm / R deg':>18} {'open3d t mm / R deg':>20} {'grid t mm / R deg':>18}")
    for scene in sorted(glob.glob(os.path.join(a.clouds, "*_scene_*.ply"))):
        name, n = os.path.basename(scene).rsplit("_scene_", 1)
        n = n[: -len(".ply")]
        model = os.path.join(a.clouds, f"{name}_model_{n}.ply")
        truth = np.asarray(json.load(open(os.path.join(a.clouds, f"{name}_truth_{n}.json")))["T_model_from_scene"])
        src = o3d.io.read_point_cloud(scene)
        src.normals = o3d.utility.Vector3dVector(np.zeros((0, 3)))
        tgt = o3d.io.read_point_cloud(model)
        best = {"single": np.inf, "o3d": np.inf, "grid": np.inf, "cells": np.inf}
        for _ in range(a.repeat):
            d = ours(a.binary, scene, model, a.inner)
            best["single"] = min(best["single"], d["seconds"])
            best["cells"] = min(best["cells"], d["register_s"])
            t0 = time.perf_counter()
            r = reg.registration_icp(src, tgt, 0.015, np.eye(4),
                                     reg.TransformationEstimationPointToPlane(), crit)
            best["o3d"] = min(best["o3d"], time.perf_counter() - t0)
            g = ours(a.binary, scene, model, a.inner, ["--grid-voxel", "0.0015"])
            best["grid"] = min(best["grid"], g["register_s"])
        e_ours = pose_error(np.asarray(d["target_from_source"]), truth)
        e_o3d = pose_error(np.asarray(r.transformation), truth)
        e_grid = pose_error(np.asarray(g["target_from_source"]), truth)
        row = dict(object=name, points=int(n), ours_single_ms=best["single"] * 1e3,
                   open3d_ms=best["o3d"] * 1e3, ratio=best["o3d"] / best["single"],
                   prepared_grid_ms=best["grid"] * 1e3, prepared_cells_ms=best["cells"] * 1e3,
                   ours_iterations=d["iterations"], grid_iterations=g["iterations"],
                   ours_err=e_ours, open3d_err=e_o3d, grid_err=e_grid)
        rows.append(row)
        print(f"{name:10} {row['ours_single_ms']:14.2f} {row['open3d_ms']:9.2f} {row['ratio']:6.2f} "
              f"{row['prepared_grid_ms']:16.2f} {row['prepared_cells_ms']:17.2f} "
              f"{e_ours[0]:8.3f} / {e_ours[1]:7.3f} {e_o3d[0]:9.3f} / {e_o3d[1]:8.3f} "
              f"{e_grid[0]:8.3f} / {e_grid[1]:7.3f}", flush=True)
    if a.json:
        with open(a.json, "w") as f:
            json.dump(rows, f, indent=1)


if __name__ == "__main__":
    main()
