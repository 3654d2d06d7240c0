"""Scan where the object may be held in the body frame for the 4-DoF arms.

For each held pose (x, z in metres, yaw in degrees; y = 0) it runs
`aerograsp rank --arms 4dof --json` on the mesh and prints the poses with
the most force-closure pairs and feasible single-arm grasps, best first.
The figures of BENCHMARKS.md ("Why the 4-DoF arms find no grasp") came from

    cargo build --release
    python3 tools/scan_4dof_hold.py datasets/ycb_052_extra_large_clamp.stl

Run from the repository root; the binary is target/release/aerograsp, or
$AEROGRASP_BIN.
"""

import json
import math
import os
import subprocess
import sys


def main():
    mesh = sys.argv[1] if len(sys.argv) > 1 else "datasets/ycb_052_extra_large_clamp.stl"
    binary = os.environ.get("AEROGRASP_BIN", "target/release/aerograsp")
    rows = []
    for x in [0.15, 0.2, 0.25, 0.3, 0.35, 0.4, 0.45]:
        for z in [-0.45, -0.35, -0.25, -0.15, -0.05, 0.05]:
            for yaw in [0, 45, 90, 135]:
                qz, qw = math.sin(math.radians(yaw) / 2), math.cos(math.radians(yaw) / 2)
                out = subprocess.run(
                    [binary, "rank", "--mesh", mesh, "--object-pose",
                     f"{x},0,{z},0,0,{qz},{qw}", "--arms", "4dof", "--json"],
                    capture_output=True, text=True, check=False)
                # Exit 1 (no feasible pair) still prints the JSON report.
                try:
                    c = json.loads(out.stdout)["counts"]
                except (json.JSONDecodeError, KeyError):
                    print(f"{x} {z} {yaw}: {out.stderr.strip()}", file=sys.stderr)
                    continue
                rows.append((c["force_closure_pairs"], c["feasible_left"],
                             c["feasible_right"], x, z, yaw, c["rejected"]))
    rows.sort(key=lambda r: r[:3], reverse=True)
    print("pairs left right x z yaw rejected")
    for r in rows[:12]:
        print(*r)


if __name__ == "__main__":
    main()
