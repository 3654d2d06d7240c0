#!/usr/bin/env bash
# Python onnxruntime vs `aerograsp detect-bench` (ort and tract) on the same
# models, input size and threads, in one session, interleaved (py, ort, py,
# ort) so that machine load drifts hit both. The figures of BENCHMARKS.md
# "Detectors (issue 8)". Needs ORT_DYLIB_PATH and the venv of README.detector.md.
#   benches/detector_compare.sh BIN PYTHON [RUNS_FASTESTDET] [RUNS_YOLO] [ROUNDS]
set -euo pipefail
BIN=$1; PY=$2; RF=${3:-300}; RY=${4:-60}
M=datasets/models
DS=$(mktemp -d); cp $M/fastestdet_test_3.jpg "$DS/"
for round in $(seq ${5:-2}); do
  for t in 1 2; do
    for m in FastestDet.onnx ir_marker_ball_yolo11n_640.onnx; do
      n=$RF; [ "$m" = FastestDet.onnx ] || n=$RY
      py=$("$PY" benches/detector_ort_python.py "$M/$m" --threads $t --warmup 10 --runs $n)
      ours=$("$BIN" detect-bench --model "$M/$m" --dataset "$DS" --backend ort --threads $t --warmup 10 --runs $n --json)
      echo "round $round $m threads $t python $(echo "$py" | python3 -c 'import json,sys; j=json.load(sys.stdin); print("min %.3f mean %.3f p50 %.3f p95 %.3f" % (j["min"], j["mean"], j["p50"], j["p95"]))') ort $(echo "$ours" | python3 -c 'import json,sys; r=json.load(sys.stdin)["results"][0]["ms"]["inference"]; print("min %.3f mean %.3f p50 %.3f p95 %.3f" % (r["min"], r["mean"], r["p50"], r["p95"]))')"
    done
  done
done
for m in FastestDet.onnx ir_marker_ball_yolo11n_640.onnx; do
  n=$RF; [ "$m" = FastestDet.onnx ] || n=$RY
  "$BIN" detect-bench --model "$M/$m" --dataset "$DS" --backend tract --warmup 5 --runs $((n / 3)) --json | python3 -c 'import json,sys; j=json.load(sys.stdin)["results"][0]; r=j["ms"]; print(j["model"], "tract 1 thread inference min %.3f mean %.3f p50 %.3f p95 %.3f pre %.3f post %.3f load_s %.3f" % (r["inference"]["min"], r["inference"]["mean"], r["inference"]["p50"], r["inference"]["p95"], r["pre"]["mean"], r["post"]["mean"], j["load_s"]))'
done
rm -rf "$DS"
