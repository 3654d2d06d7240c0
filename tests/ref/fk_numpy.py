#!/usr/bin/env python3
"""Independent NumPy FK of the hecatonquiros 6-DoF arm, read directly from
../shared/ARMS.md (OpenRAVE offset-chain rules), for tests/kinematics.rs.

Rules: a body's rest pose in its parent is [R | t], t in the parent frame,
R = R_last @ ... @ R_first for the listed fixed-axis rotations; a joint turns
the child about its axis (child frame) through the child origin:
child = parent @ [R | t] @ Rot(axis, q). Base = the "top" body.

Writes tests/ref/fk_6dof_numpy.csv: q1..q6 (rad), then the tool pose as
r11,r12,r13,tx,r21,r22,r23,ty,r31,r32,r33,tz. Run:
    python3 tests/ref/fk_numpy.py   (needs numpy)
"""
import os

import numpy as np


def rot(axis, ang):
    a = np.asarray(axis, float)
    a = a / np.linalg.norm(a)
    K = np.array([[0, -a[2], a[1]], [a[2], 0, -a[0]], [-a[1], a[0], 0]])
    return np.eye(3) + np.sin(ang) * K + (1 - np.cos(ang)) * (K @ K)


def T(R=np.eye(3), t=(0, 0, 0)):
    M = np.eye(4)
    M[:3, :3] = R
    M[:3, 3] = t
    return M


AX = {"x": (1, 0, 0), "y": (0, 1, 0), "z": (0, 0, 1)}


def rest(t, rots):
    R = np.eye(3)
    for ax, deg in rots:
        R = rot(AX[ax], np.radians(deg)) @ R
    return T(R, t)


# (translation, rotations, joint axis or None) from ARMS.md, 6-DoF arm
STEPS = [
    ((0, 0, 0.03), [], (0, 0, -1)),                                # bottom, J0
    ((0, 0, 0.03), [("x", -90), ("y", -90), ("z", 180)], (0, 0, 1)),  # link 1, J1
    ((0.148, 0, 0), [], (0, 0, 1)),                                # link 2, J2
    ((0.06, 0, 0), [("y", 90)], (0, 0, -1)),                       # effector connector, J3
    ((0, 0, 0), [], None),                                         # wrist 1
    ((0, 0, 0.115), [("y", -90)], (0, 0, 1)),                      # wrist 2, J4
    ((0.04, 0, 0), [("y", 90)], (0, 0, -1)),                       # wrist 3, J5
    ((-0.015, 0, 0.15), [], None),                                 # tool point
]
LIM = np.radians([[-110, 110]] * 4 + [[-100, 100]] * 2)


def fk(q):
    M = np.eye(4)
    j = 0
    for t, rots, axis in STEPS:
        M = M @ rest(t, rots)
        if axis is not None:
            M = M @ T(rot(axis, q[j]))
            j += 1
    return M


def main():
    rng = np.random.default_rng(3)
    q = rng.uniform(LIM[:, 0], LIM[:, 1], size=(200, 6))
    rows = [np.concatenate([qi, fk(qi)[:3, :].reshape(12)]) for qi in q]
    out = os.path.join(os.path.dirname(os.path.abspath(__file__)), "fk_6dof_numpy.csv")
    hdr = ",".join([f"q{i + 1}" for i in range(6)] + ["r11", "r12", "r13", "tx", "r21", "r22", "r23",
                                                     "ty", "r31", "r32", "r33", "tz"])
    np.savetxt(out, np.array(rows), fmt="%.17g", delimiter=",", header=hdr, comments="")
    print(f"wrote {len(rows)} rows -> {out}")


if __name__ == "__main__":
    main()
