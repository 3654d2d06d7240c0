#!/usr/bin/env python3
"""Regenerates the bad-input corpus of tests/data/bad (never hand-edit the files).

Each file is one way a mesh file can be wrong; `aerograsp graspgen` must exit 2
with one line naming the file and the problem, and never panic.
Run: python3 tests/data/bad/make_bad.py
"""
import os
import random
import struct

here = os.path.dirname(os.path.abspath(__file__))


def w(name, data):
    with open(os.path.join(here, name), "wb") as f:
        f.write(data if isinstance(data, bytes) else data.encode())


def stl_binary(tris):
    out = bytearray(b"binary stl".ljust(80, b" "))
    out += struct.pack("<I", len(tris))
    for t in tris:
        out += struct.pack("<3f", 0, 0, 0)
        for v in t:
            out += struct.pack("<3f", *v)
        out += b"\0\0"
    return bytes(out)


tet = [((0, 0, 0), (1, 0, 0), (0, 1, 0)), ((0, 0, 0), (0, 0, 1), (1, 0, 0)),
       ((0, 0, 0), (0, 1, 0), (0, 0, 1)), ((1, 0, 0), (0, 0, 1), (0, 1, 0))]

w("empty.stl", b"")
w("empty.obj", b"")
w("truncated.stl", stl_binary(tet)[:84 + 50 * 2 + 17])
w("short.stl", b"\x00" * 40)
w("nan_vertex.stl", stl_binary([((0, 0, 0), (float("nan"), 0, 0), (0, 1, 0))] + tet[1:]))
w("truncated_ascii.stl", "solid t\n facet normal 0 0 1\n  outer loop\n   vertex 0 0 0\n   vertex 1 0 0\n")
w("nan_vertex.obj", "v 0 0 0\nv 1 0 0\nv 0 nan 0\nv 0 0 1\nf 1 2 3\nf 1 2 4\nf 1 3 4\nf 2 3 4\n")
w("inf_vertex.ply", "ply\nformat ascii 1.0\nelement vertex 3\nproperty float x\nproperty float y\n"
  "property float z\nelement face 1\nproperty list uchar int vertex_indices\nend_header\n"
  "0 0 0\n1 inf 0\n0 1 0\n3 0 1 2\n")
w("index_out_of_range.obj", "v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 7\n")
w("index_out_of_range.ply", "ply\nformat ascii 1.0\nelement vertex 3\nproperty float x\nproperty float y\n"
  "property float z\nelement face 1\nproperty list uchar int vertex_indices\nend_header\n"
  "0 0 0\n1 0 0\n0 1 0\n3 0 1 9\n")
w("bad_header.ply", "ply\nformat ascii 1.0\nelement vertex three\nproperty float x\nend_header\n")
w("no_end_header.ply", "ply\nformat ascii 1.0\nelement vertex 3\nproperty float x\n")
body = struct.pack("<9f", 0, 0, 0, 1, 0, 0, 0, 1, 0)
w("truncated_binary.ply", b"ply\nformat binary_little_endian 1.0\nelement vertex 3\nproperty float x\n"
  b"property float y\nproperty float z\nelement face 1\nproperty list uchar int vertex_indices\n"
  b"end_header\n" + body[:30])
w("no_faces.obj", "v 0 0 0\nv 1 0 0\nv 0 1 0\n")
w("degenerate_only.obj", "v 0 0 0\nv 1 0 0\nv 2 0 0\nf 1 2 3\nf 1 1 2\n")
rng = random.Random(7)
w("garbage.stl", bytes(rng.randrange(256) for _ in range(1000)))
w("garbage.ply", bytes(rng.randrange(256) for _ in range(1000)))
w("garbage.obj", bytes(rng.randrange(256) for _ in range(1000)))
w("unknown_format.xyz", "0 0 0\n")
