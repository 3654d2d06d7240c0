#!/usr/bin/env python3
"""Independent check of an exported detector: run the ONNX with onnxruntime
on a sim-dataset folder and report per-class AP50 and AP50-95 (COCO-style,
101-point), plus the 1-thread latency.

  python tools/train_detector/eval.py --model models/<stem>.onnx --data DIR [DIR...]

Reads the sidecar <stem>.detector.json for the input size and class names;
pre-processing is the Rust one (bilinear stretch, RGB, /255). Boxes are
compared in original image pixels.
"""

import argparse
import json
import os
import sys
import time

import numpy as np

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
import common  # noqa: E402


def main():
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--model", required=True)
    p.add_argument("--data", nargs="+", required=True)
    p.add_argument("--threads", type=int, default=1, help="onnxruntime intra-op threads")
    p.add_argument("--conf", type=float, default=0.001, help="score threshold for AP (COCO practice)")
    p.add_argument("--nms-iou", type=float, default=0.6)
    p.add_argument("--limit", type=int, default=None)
    p.add_argument("--latency-runs", type=int, default=100)
    args = p.parse_args()
    import onnxruntime as ort

    side_path = os.path.splitext(args.model)[0] + ".detector.json"
    side = json.load(open(side_path)) if os.path.exists(side_path) else {}
    so = ort.SessionOptions()
    so.intra_op_num_threads = args.threads
    so.inter_op_num_threads = 1
    sess = ort.InferenceSession(args.model, so, providers=["CPUExecutionProvider"])
    inp = sess.get_inputs()[0]
    _, _, H, W = inp.shape
    W, H = side.get("width", W), side.get("height", H)
    names = side.get("classes") or common.read_names(args.data[0])
    nc = len(names)
    scale = side.get("scale", 1.0 / 255.0)

    items = []
    for d in args.data:
        items += common.list_items(d)
    if args.limit:
        items = items[:args.limit]
    dets, gts = [], []
    shape_seen = None
    for ip, lp in items:
        img = common.load_image(ip)
        ih, iw = img.shape[:2]
        x = (common.resize_bilinear(img, W, H) * scale)[None].astype(np.float32)
        out = sess.run(None, {inp.name: x})[0]
        shape_seen = out.shape
        assert out.ndim == 3 and out.shape[0] == 1 and out.shape[1] == 4 + nc, out.shape
        b, s, k = common.postprocess(out[0], conf=args.conf, iou_thr=args.nms_iou)
        b = b * np.array([iw / W, ih / H, iw / W, ih / H], np.float32)
        dets.append((b, s, k))
        lab = common.read_labels(lp)
        gb = common.xywh_to_xyxy(lab[:, 1:5] * np.array([iw, ih, iw, ih], np.float32)).reshape(-1, 4)
        gts.append((gb, lab[:, 0].astype(np.int64)))
    ap, records, npos = common.average_precision(dets, gts, nc)
    thr, f1 = common.best_f1_threshold(records, npos)

    x = np.random.default_rng(0).random((1, 3, H, W), dtype=np.float32)
    for _ in range(20):
        sess.run(None, {inp.name: x})
    t = time.perf_counter()
    for _ in range(args.latency_runs):
        sess.run(None, {inp.name: x})
    ms = (time.perf_counter() - t) * 1000 / args.latency_runs

    print(f"model {args.model}: input {W}x{H}, output {list(shape_seen)}, {len(items)} images")
    print(f"{'class':28s} {'n':>5s} {'AP50':>6s} {'AP50-95':>8s}")
    for i, n in enumerate(names):
        print(f"{n:28s} {npos[i]:5d} {ap[i, 0]:6.3f} {np.nanmean(ap[i]):8.3f}")
    print(f"{'mean':28s} {npos.sum():5d} {np.nanmean(ap[:, 0]):6.3f} {np.nanmean(ap):8.3f}")
    print(f"best-F1 score threshold {thr} (F1 {f1:.3f} at IoU 0.5); sidecar has {side.get('score_threshold')}")
    print(f"onnxruntime latency: {ms:.2f} ms/image ({args.threads} intra-op thread(s), "
          f"mean of {args.latency_runs} after 20 warm-up runs)")


if __name__ == "__main__":
    main()
