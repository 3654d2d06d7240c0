#!/usr/bin/env python3
"""Regenerates the detector part of the bad-input corpus (never hand-edit).

not_onnx.onnx       text, not a protobuf model
unknown_layout.onnx a valid ONNX model (Identity, [1,3,32,32] -> [1,3,32,32])
                    whose output matches no detector layout
bad_image.jpg       a JPEG signature followed by garbage
Needs the `onnx` package (PyPI): python3 -m venv /tmp/refvenv &&
/tmp/refvenv/bin/pip install onnx && /tmp/refvenv/bin/python tests/data/bad/make_bad_detector.py
"""
import os

import onnx
from onnx import TensorProto, helper

here = os.path.dirname(os.path.abspath(__file__))
with open(os.path.join(here, "not_onnx.onnx"), "w") as f:
    f.write("this is not an ONNX model\n")
with open(os.path.join(here, "bad_image.jpg"), "wb") as f:
    f.write(b"\xff\xd8\xff\xe0" + bytes(range(256)) * 4)
x = helper.make_tensor_value_info("images", TensorProto.FLOAT, [1, 3, 32, 32])
y = helper.make_tensor_value_info("out", TensorProto.FLOAT, [1, 3, 32, 32])
g = helper.make_graph([helper.make_node("Identity", ["images"], ["out"])], "identity", [x], [y])
m = helper.make_model(g, opset_imports=[helper.make_opsetid("", 13)], producer_name="aerograsp tests")
m.ir_version = 8
onnx.checker.check_model(m)
onnx.save(m, os.path.join(here, "unknown_layout.onnx"))
