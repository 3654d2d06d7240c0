"""Shared pieces of train.py and eval.py: dataset reading, the resize that
matches the Rust pre-processing, the detector network, decoding, NMS and
COCO-style AP. Only numpy, pillow and (for the network) torch."""

import os
import glob

import numpy as np
from PIL import Image

IOU_THRESHOLDS = np.round(np.arange(0.5, 0.951, 0.05), 2)


# --------------------------------------------------------------------------
# Dataset


def read_names(folder):
    with open(os.path.join(folder, "names.txt")) as f:
        return [l.strip() for l in f if l.strip()]


def list_items(folder):
    """(image path, label path) pairs of a sim-dataset folder, sorted by name."""
    imgs = sorted(
        p
        for ext in ("png", "jpg", "jpeg")
        for p in glob.glob(os.path.join(folder, "images", "*." + ext))
    )
    if not imgs:
        raise SystemExit(f"no images/*.png or *.jpg in {folder}")
    out = []
    for p in imgs:
        stem = os.path.splitext(os.path.basename(p))[0]
        out.append((p, os.path.join(folder, "labels", stem + ".txt")))
    return out


def read_labels(path):
    """YOLO label file -> float32 [k, 5] (class, cx, cy, w, h as fractions)."""
    rows = []
    if os.path.exists(path):
        with open(path) as f:
            for line in f:
                p = line.split()
                if len(p) >= 5:
                    rows.append([float(v) for v in p[:5]])
    return np.array(rows, dtype=np.float32).reshape(-1, 5)


def resize_bilinear(img, w, h):
    """uint8 HxWx3 -> float32 3xhxw (0..255). Bilinear with half-pixel centres
    and OpenCV clamping, x first then y: the same arithmetic as
    src/perception/detector/preprocess.rs (stretch)."""
    ih, iw = img.shape[:2]

    def axis(n_out, n_in):
        s = np.float32(n_in) / np.float32(n_out)
        f = np.maximum((np.arange(n_out, dtype=np.float32) + 0.5) * s - 0.5, 0.0)
        i0 = np.minimum(np.floor(f).astype(np.int64), n_in - 1)
        i1 = np.minimum(i0 + 1, n_in - 1)
        return i0, i1, (f - i0).astype(np.float32)

    x0, x1, fx = axis(w, iw)
    y0, y1, fy = axis(h, ih)
    src = img.astype(np.float32)
    rows = src[:, x0] * (1 - fx)[None, :, None] + src[:, x1] * fx[None, :, None]
    out = rows[y0] * (1 - fy)[:, None, None] + rows[y1] * fy[:, None, None]
    return np.ascontiguousarray(out.transpose(2, 0, 1))


def load_image(path):
    return np.asarray(Image.open(path).convert("RGB"))


# --------------------------------------------------------------------------
# Boxes, NMS, AP


def xywh_to_xyxy(b):
    b = np.asarray(b, dtype=np.float32)
    return np.stack([b[..., 0] - b[..., 2] / 2, b[..., 1] - b[..., 3] / 2,
                     b[..., 0] + b[..., 2] / 2, b[..., 1] + b[..., 3] / 2], -1)


def box_iou(a, b):
    """[n,4] x [m,4] corner boxes -> [n,m] IoU."""
    lt = np.maximum(a[:, None, :2], b[None, :, :2])
    rb = np.minimum(a[:, None, 2:], b[None, :, 2:])
    inter = np.clip(rb - lt, 0, None).prod(-1)
    aa = np.clip(a[:, 2:] - a[:, :2], 0, None).prod(-1)
    ab = np.clip(b[:, 2:] - b[:, :2], 0, None).prod(-1)
    return inter / np.maximum(aa[:, None] + ab[None, :] - inter, 1e-9)


def nms(boxes, scores, iou_thr):
    order = np.argsort(-scores, kind="stable")
    keep = []
    while order.size:
        i = order[0]
        keep.append(i)
        if order.size == 1:
            break
        iou = box_iou(boxes[i:i + 1], boxes[order[1:]])[0]
        order = order[1:][iou <= iou_thr]
    return np.array(keep, dtype=np.int64)


def postprocess(out, conf=0.001, iou_thr=0.6, max_det=100, pre_nms=1000):
    """One image's [4+nc, N] output (cx, cy, w, h in input pixels, class
    scores) -> (corner boxes [k,4], scores [k], classes [k]). Best class per
    column and class-aware NMS, like the Rust decoder."""
    cls = out[4:].argmax(0)
    sc = out[4:].max(0)
    m = sc > conf
    boxes, sc, cls = xywh_to_xyxy(out[:4, m].T), sc[m], cls[m]
    if sc.size > pre_nms:
        top = np.argsort(-sc, kind="stable")[:pre_nms]
        boxes, sc, cls = boxes[top], sc[top], cls[top]
    keep = []
    for c in np.unique(cls):
        idx = np.nonzero(cls == c)[0]
        keep.append(idx[nms(boxes[idx], sc[idx], iou_thr)])
    if keep:
        keep = np.concatenate(keep)
        keep = keep[np.argsort(-sc[keep], kind="stable")][:max_det]
    else:
        keep = np.zeros(0, dtype=np.int64)
    return boxes[keep], sc[keep], cls[keep]


def match_image(boxes, scores, classes, gt_boxes, gt_classes):
    """Greedy COCO matching in one image: [k, 10] true-positive flags per
    detection (in the given order, which must be by descending score)."""
    tp = np.zeros((len(scores), len(IOU_THRESHOLDS)), dtype=bool)
    for c in np.unique(classes):
        d = np.nonzero(classes == c)[0]
        g = gt_boxes[gt_classes == c]
        if len(g) == 0 or len(d) == 0:
            continue
        iou = box_iou(boxes[d], g)
        for t_i, thr in enumerate(IOU_THRESHOLDS):
            used = np.zeros(len(g), dtype=bool)
            for r in np.nonzero(iou.max(1) >= thr)[0]:
                cand = np.where(used, -1.0, iou[r])
                j = int(cand.argmax())
                if cand[j] >= thr:
                    used[j] = True
                    tp[d[r], t_i] = True
                    if used.all():
                        break
    return tp


def average_precision(dets, gts, nc):
    """COCO-style AP. dets: per image (boxes [k,4], scores [k], classes [k]),
    each sorted by descending score; gts: per image (boxes [g,4], classes
    [g]), same coordinates. Returns (ap [nc, 10] over IoU 0.50:0.05:0.95,
    NaN for a class without ground truth, 101-point interpolated; records
    (scores, classes, tp [k,10]) of all detections; npos [nc])."""
    sc, cl, tp = [], [], []
    for (b, s, k), (gb, gk) in zip(dets, gts):
        sc.append(s)
        cl.append(k)
        tp.append(match_image(b, s, k, gb, gk))
    sc = np.concatenate(sc) if sc else np.zeros(0)
    cl = np.concatenate(cl) if cl else np.zeros(0, dtype=np.int64)
    tp = np.concatenate(tp) if tp else np.zeros((0, len(IOU_THRESHOLDS)), dtype=bool)
    npos = np.array([sum(int((g[1] == c).sum()) for g in gts) for c in range(nc)])
    ap = np.full((nc, len(IOU_THRESHOLDS)), np.nan)
    rs = np.linspace(0, 1, 101)
    for c in range(nc):
        if npos[c] == 0:
            continue
        m = np.nonzero(cl == c)[0]
        m = m[np.argsort(-sc[m], kind="stable")]
        t = tp[m].astype(np.float64)
        ctp = np.cumsum(t, 0)
        cfp = np.cumsum(1 - t, 0)
        for t_i in range(len(IOU_THRESHOLDS)):
            if len(m) == 0:
                ap[c, t_i] = 0.0
                continue
            rec = ctp[:, t_i] / npos[c]
            prec = ctp[:, t_i] / np.maximum(ctp[:, t_i] + cfp[:, t_i], 1e-9)
            prec = np.maximum.accumulate(prec[::-1])[::-1]
            inds = np.searchsorted(rec, rs, side="left")
            q = np.where(inds < len(prec), prec[np.minimum(inds, len(prec) - 1)], 0.0)
            ap[c, t_i] = q.mean()
    return ap, (sc, cl, tp), npos


def best_f1_threshold(records, npos, lo=0.05, hi=0.9):
    """Score threshold that maximises the micro F1 at IoU 0.5."""
    sc, _, tp = records
    best = (0.25, -1.0)
    for thr in np.arange(lo, hi + 1e-9, 0.05):
        m = sc > thr
        t = int(tp[m, 0].sum())
        fp = int(m.sum()) - t
        fn = int(npos.sum()) - t
        f1 = 2 * t / max(2 * t + fp + fn, 1)
        if f1 > best[1] + 1e-9:
            best = (float(round(thr, 2)), f1)
    return best


# --------------------------------------------------------------------------
# The network (torch is imported lazily so eval.py needs only onnxruntime)


def build_model(nc, width, height, **kw):
    from model import Detector
    return Detector(nc, width, height, **kw)
