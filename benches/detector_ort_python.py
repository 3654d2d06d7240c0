#!/usr/bin/env python3
"""Python onnxruntime's inference time on a model, the peer figure of
`aerograsp detect-bench` (BENCHMARKS.md, "Detectors"): same model, same
input size, same intra-op threads, same session options (all graph
optimisations, sequential execution), timed around session.run only.

    /tmp/ortvenv/bin/python benches/detector_ort_python.py MODEL.onnx --threads 1 --warmup 10 --runs 200
prints one JSON object: min, mean, p50, p95 milliseconds.
"""
import argparse, json, time

import numpy as np
import onnxruntime as ort

ap = argparse.ArgumentParser()
ap.add_argument("model")
ap.add_argument("--threads", type=int, default=1)
ap.add_argument("--warmup", type=int, default=10)
ap.add_argument("--runs", type=int, default=200)
ap.add_argument("--cuda", action="store_true")
a = ap.parse_args()
so = ort.SessionOptions()
so.intra_op_num_threads = a.threads
so.graph_optimization_level = ort.GraphOptimizationLevel.ORT_ENABLE_ALL
prov = ["CUDAExecutionProvider"] if a.cuda else ["CPUExecutionProvider"]
s = ort.InferenceSession(a.model, so, providers=prov)
inp = s.get_inputs()[0]
shape = [d if isinstance(d, int) and d > 0 else 640 for d in inp.shape]
x = np.random.default_rng(0).random(shape, dtype=np.float32)
for _ in range(a.warmup):
    s.run(None, {inp.name: x})
ms = []
for _ in range(a.runs):
    t = time.perf_counter()
    s.run(None, {inp.name: x})
    ms.append((time.perf_counter() - t) * 1e3)
ms.sort()
pct = lambda p: ms[max(1, int(np.ceil(p / 100 * len(ms)))) - 1]
print(json.dumps({"model": a.model, "threads": a.threads, "onnxruntime": ort.__version__,
                  "providers": s.get_providers(), "runs": a.runs,
                  "min": ms[0], "mean": sum(ms) / len(ms), "p50": pct(50), "p95": pct(95)}))
