#!/usr/bin/env python3
"""Train the tiny detector from scratch on sim-dataset folders (CPU) and
export ONNX in the ultralytics v8 layout ([1, 4 + nc, N]) with its sidecar.

  python tools/train_detector/train.py --data DIR [DIR...] [--val DIR] \\
      --out models/<stem>.onnx --epochs E --seed S --threads T --max-minutes M

Writes <stem>.onnx, <stem>.detector.json, <stem>.curve.csv, <stem>.models.md.
See README.md beside this file.
"""

import argparse
import copy
import json
import math
import os
import random
import sys
import time
from concurrent.futures import ThreadPoolExecutor

import numpy as np

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
import common  # noqa: E402


def parse_args():
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--data", nargs="+", required=True, help="training dataset folder(s)")
    p.add_argument("--val", nargs="*", default=None, help="validation folder(s); default: a seeded hold-out")
    p.add_argument("--val-fraction", type=float, default=0.1, help="hold-out share when --val is absent")
    p.add_argument("--out", required=True, help="output .onnx path (stem used for the side files)")
    p.add_argument("--epochs", type=int, default=30)
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--threads", type=int, default=1)
    p.add_argument("--max-minutes", type=float, default=45.0, help="hard cap on the whole run")
    p.add_argument("--width", type=int, default=320)
    p.add_argument("--height", type=int, default=240)
    p.add_argument("--batch", type=int, default=16)
    p.add_argument("--lr", type=float, default=3e-3)
    p.add_argument("--weight-decay", type=float, default=5e-4)
    p.add_argument("--soft-targets", action="store_true", help="TAL-normalised class targets instead of 1")
    p.add_argument("--no-aug", action="store_true", help="disable augmentation")
    p.add_argument("--mosaic", type=float, default=0.5, help="share of 2x2 mosaic samples")
    p.add_argument("--nms-iou", type=float, default=0.5)
    p.add_argument("--max-detections", type=int, default=100)
    p.add_argument("--score-threshold", type=float, default=None,
                   help="sidecar score threshold (default: best F1 on validation)")
    p.add_argument("--dataset-note", default=None, help="text for the models.md snippet")
    p.add_argument("--limit", type=int, default=None, help="use only the first N training images")
    return p.parse_args()


# --------------------------------------------------------------------------
# Data


def load_folders(folders, width, height, threads, names_ref=None, limit=None):
    items = []
    names = None
    for f in folders:
        n = common.read_names(f)
        if names is None:
            names = n
        elif n != names:
            raise SystemExit(f"{f}/names.txt differs from {folders[0]}/names.txt")
        items += common.list_items(f)
    if names_ref is not None and names != names_ref:
        raise SystemExit("validation names.txt differs from the training one")
    if limit:
        items = items[:limit]

    def one(it):
        img = common.load_image(it[0])
        ih, iw = img.shape[:2]
        x = np.clip(np.rint(common.resize_bilinear(img, width, height)), 0, 255).astype(np.uint8)
        lab = common.read_labels(it[1])
        # to input-pixel corner boxes
        b = common.xywh_to_xyxy(lab[:, 1:5] * np.array([width, height, width, height], np.float32))
        return x, lab[:, 0].astype(np.int64), b.reshape(-1, 4)

    with ThreadPoolExecutor(max(1, threads)) as ex:
        res = list(ex.map(one, items))
    imgs = np.stack([r[0] for r in res])
    return imgs, [r[1] for r in res], [r[2] for r in res], names, [i[0] for i in items]


# --------------------------------------------------------------------------
# Augmentation (on a batch, in torch)


def make_batch(torch, F, imgs, boxes, classes, idx, gen, width, height, aug=True, mosaic=0.5):
    """A training batch: float [B,3,H,W] in 0..1, boxes (input px corners)
    and classes per image. With aug: mosaic of 4 images (probability
    `mosaic`), flip, scale/translate/aspect jitter, colour jitter, noise,
    blur; labels follow the geometry."""
    B = len(idx)
    if not aug:
        return (torch.from_numpy(imgs[idx]).float() / 255.0, [boxes[i] for i in idx], [classes[i] for i in idx])
    u = lambda *s: torch.rand(*s, generator=gen)  # noqa: E731
    W, H = width, height
    # source per sample: the image itself, or a 2W x 2H mosaic of 4 images
    mos = u(B) < mosaic
    CWs = torch.where(mos, 2.0 * W, 1.0 * W)
    CHs = torch.where(mos, 2.0 * H, 1.0 * H)
    cb, ck = [], []
    canvases = []
    for i, j in enumerate(idx):
        if mos[i]:
            parts = [int(j)] + torch.randint(0, len(imgs), (3,), generator=gen).tolist()
            offs = [(0, 0), (W, 0), (0, H), (W, H)]
            c = np.empty((3, 2 * H, 2 * W), np.uint8)
            for p, (ox, oy) in zip(parts, offs):
                c[:, oy:oy + H, ox:ox + W] = imgs[p]
            canvases.append(c)
        else:
            parts, offs = [int(j)], [(0, 0)]
        cb.append(np.concatenate([boxes[p] + np.array([ox, oy, ox, oy], np.float32)
                                  for p, (ox, oy) in zip(parts, offs)]).reshape(-1, 4))
        ck.append(np.concatenate([classes[p] for p in parts]))
    flip = u(B) < 0.5
    scale = torch.where(mos, 0.5 + 0.5 * u(B), 0.7 + 0.6 * u(B))
    aspect = 1.0 + 0.2 * (u(B) - 0.5)
    sx, sy = scale * aspect.sqrt(), scale / aspect.sqrt()
    rx = torch.where(mos, (sx * W - W / 2).clamp(min=0), torch.full((B,), 0.15 * W))
    ry = torch.where(mos, (sy * H - H / 2).clamp(min=0), torch.full((B,), 0.15 * H))
    tx, ty = (2 * u(B) - 1) * rx, (2 * u(B) - 1) * ry
    fx = torch.where(flip, -1.0, 1.0)
    # output pixel x_o -> source x_c = fx * (x_o - W/2 - tx) / sx + CW/2, in normalised coordinates
    theta = torch.zeros(B, 2, 3)
    theta[:, 0, 0] = fx * (W / CWs) / sx
    theta[:, 0, 2] = -fx * (W / CWs) * (2 * tx / W) / sx
    theta[:, 1, 1] = (H / CHs) / sy
    theta[:, 1, 2] = -(H / CHs) * (2 * ty / H) / sy
    x = torch.empty(B, 3, H, W)
    for sel, src in ((mos, canvases), (~mos, None)):
        ii = torch.nonzero(sel).flatten()
        if len(ii) == 0:
            continue
        if src is None:
            src = torch.from_numpy(imgs[np.asarray(idx)[ii.numpy()]])
        else:
            src = torch.from_numpy(np.stack(src))
        grid = F.affine_grid(theta[ii], [len(ii), 3, H, W], align_corners=False)
        x[ii] = F.grid_sample(src.float() / 255.0 - 0.5, grid, mode="bilinear", padding_mode="zeros",
                              align_corners=False) + 0.5
    boxes, classes = cb, ck
    width, height = W, H
    nb, nk = [], []
    for i in range(B):
        b = boxes[i].copy()
        if len(b):
            CW, CH = float(CWs[i]), float(CHs[i])
            if flip[i]:
                b[:, [0, 2]] = CW - b[:, [2, 0]]
            b[:, [0, 2]] = (b[:, [0, 2]] - CW / 2) * float(sx[i]) + width / 2 + float(tx[i])
            b[:, [1, 3]] = (b[:, [1, 3]] - CH / 2) * float(sy[i]) + height / 2 + float(ty[i])
            area0 = (b[:, 2] - b[:, 0]) * (b[:, 3] - b[:, 1])
            b[:, [0, 2]] = b[:, [0, 2]].clip(0, width)
            b[:, [1, 3]] = b[:, [1, 3]].clip(0, height)
            w, h = b[:, 2] - b[:, 0], b[:, 3] - b[:, 1]
            keep = (w > 2) & (h > 2) & (w * h > 0.35 * area0)
            nb.append(b[keep])
            nk.append(classes[i][keep])
        else:
            nb.append(b)
            nk.append(classes[i])
    # colour: hue rotation and saturation in YIQ, value gain, contrast
    to_yiq = torch.tensor([[0.299, 0.587, 0.114], [0.596, -0.274, -0.322], [0.211, -0.523, 0.312]])
    from_yiq = torch.linalg.inv(to_yiq)
    ang = (u(B) - 0.5) * 2 * math.pi * 0.06
    sat = 0.4 + 1.2 * u(B)
    val = 0.6 + 0.8 * u(B)
    m = torch.zeros(B, 3, 3)
    m[:, 0, 0] = 1
    m[:, 1, 1] = torch.cos(ang) * sat
    m[:, 1, 2] = -torch.sin(ang) * sat
    m[:, 2, 1] = torch.sin(ang) * sat
    m[:, 2, 2] = torch.cos(ang) * sat
    m = val[:, None, None] * (from_yiq @ m @ to_yiq)
    x = torch.einsum("bij,bjhw->bihw", m, x)
    con = 0.7 + 0.6 * u(B, 1, 1, 1)
    mean = x.mean((1, 2, 3), keepdim=True)
    x = (x - mean) * con + mean
    noisy = torch.nonzero(u(B) < 0.3).flatten()
    if len(noisy):
        x[noisy] += 0.03 * torch.randn((len(noisy),) + tuple(x.shape[1:]), generator=gen)
    x = x.clamp(0, 1)
    # occasional blur (3x3 box)
    blur = u(B) < 0.15
    if blur.any():
        xb = F.avg_pool2d(F.pad(x[blur], (1, 1, 1, 1), mode="replicate"), 3, 1)
        x = x.clone()
        x[blur] = xb
    return x, nb, nk


# --------------------------------------------------------------------------
# Assignment and loss (task-aligned, YOLOv8-style)


def pairwise_iou(torch, a, b):
    """a [B,M,4], b [B,N,4] corner boxes -> [B,M,N]."""
    lt = torch.maximum(a[:, :, None, :2], b[:, None, :, :2])
    rb = torch.minimum(a[:, :, None, 2:], b[:, None, :, 2:])
    inter = (rb - lt).clamp(min=0).prod(-1)
    aa = (a[..., 2:] - a[..., :2]).clamp(min=0).prod(-1)
    ab = (b[..., 2:] - b[..., :2]).clamp(min=0).prod(-1)
    return inter / (aa[:, :, None] + ab[:, None, :] - inter + 1e-9)


def ciou(torch, p, g):
    """p, g [K,4] corner boxes -> CIoU [K]."""
    eps = 1e-7
    lt = torch.maximum(p[:, :2], g[:, :2])
    rb = torch.minimum(p[:, 2:], g[:, 2:])
    inter = (rb - lt).clamp(min=0).prod(-1)
    wp, hp = p[:, 2] - p[:, 0], p[:, 3] - p[:, 1]
    wg, hg = g[:, 2] - g[:, 0], g[:, 3] - g[:, 1]
    union = wp * hp + wg * hg - inter + eps
    iou = inter / union
    cw = torch.maximum(p[:, 2], g[:, 2]) - torch.minimum(p[:, 0], g[:, 0])
    ch = torch.maximum(p[:, 3], g[:, 3]) - torch.minimum(p[:, 1], g[:, 1])
    c2 = cw ** 2 + ch ** 2 + eps
    rho2 = ((p[:, 0] + p[:, 2] - g[:, 0] - g[:, 2]) ** 2 + (p[:, 1] + p[:, 3] - g[:, 1] - g[:, 3]) ** 2) / 4
    v = (4 / math.pi ** 2) * (torch.atan(wg / (hg + eps)) - torch.atan(wp / (hp + eps))) ** 2
    with torch.no_grad():
        alpha = v / (v - iou + 1 + eps)
    return iou - (rho2 / c2 + v * alpha)


def compute_loss(torch, F, model, raw, boxes, classes, topk=10, alpha=0.5, beta=6.0, radius=1.0, hard=True):
    """Task-aligned assignment (candidates: points inside the box or within
    `radius` strides of its centre; top `topk` by cls^alpha * IoU^beta).
    Class targets 1 for positives (hard) or the normalised alignment metric;
    BCE on all points plus CIoU on positives."""
    B, C, N = raw.shape
    nc = C - 4
    dec = model.decode_boxes(raw)  # [B,4,N] cx cy w h
    pred = torch.stack([dec[:, 0] - dec[:, 2] / 2, dec[:, 1] - dec[:, 3] / 2,
                        dec[:, 0] + dec[:, 2] / 2, dec[:, 1] + dec[:, 3] / 2], -1)  # [B,N,4]
    logits = raw[:, 4:].transpose(1, 2)  # [B,N,nc]
    M = max(1, max(len(b) for b in boxes))
    gt = torch.zeros(B, M, 4)
    gc = torch.zeros(B, M, dtype=torch.long)
    gv = torch.zeros(B, M, dtype=torch.bool)
    for i, (b, k) in enumerate(zip(boxes, classes)):
        if len(b):
            gt[i, :len(b)] = torch.from_numpy(b)
            gc[i, :len(b)] = torch.from_numpy(k)
            gv[i, :len(b)] = True
    target = torch.zeros(B, N, nc)
    fg = torch.zeros(B, N, dtype=torch.bool)
    tbox = torch.zeros(B, N, 4)
    if gv.any():
        with torch.no_grad():
            pts = model.points.T  # [N,2]
            st = model.point_strides
            iou = pairwise_iou(torch, gt, pred.detach())  # [B,M,N]
            scores = torch.sigmoid(logits.detach())  # [B,N,nc]
            cls_s = scores.gather(2, gc[:, None, :].expand(B, N, M)).transpose(1, 2)  # [B,M,N]
            px, py = pts[:, 0], pts[:, 1]
            in_box = ((px[None, None] > gt[..., 0:1]) & (px[None, None] < gt[..., 2:3])
                      & (py[None, None] > gt[..., 1:2]) & (py[None, None] < gt[..., 3:4]))
            cx = (gt[..., 0:1] + gt[..., 2:3]) / 2
            cy = (gt[..., 1:2] + gt[..., 3:4]) / 2
            in_ctr = ((px[None, None] - cx).abs() < radius * st) & ((py[None, None] - cy).abs() < radius * st)
            cand = (in_box | in_ctr) & gv[..., None]
            metric = cls_s.pow(alpha) * iou.pow(beta) * cand
            sel = metric + cand.float() * 1e-9
            k = min(topk, N)
            top = sel.topk(k, dim=2).indices
            mask = torch.zeros_like(cand).scatter_(2, top, True) & cand
            # a point claimed by several boxes keeps the one of highest IoU
            multi = mask.sum(1) > 1  # [B,N]
            if multi.any():
                best = iou.argmax(1)  # [B,N]
                one = F.one_hot(best, M).transpose(1, 2).bool()
                mask = torch.where(multi[:, None, :], one & cand, mask)
            fg = mask.any(1)
            gi = mask.float().argmax(1)  # [B,N]
            am = metric * mask
            am_max = am.amax(2, keepdim=True)
            iou_max = (iou * mask).amax(2, keepdim=True)
            norm = (am * iou_max / (am_max + 1e-9)).amax(1)  # [B,N]
            tcls = gc.gather(1, gi)
            if hard:
                norm = torch.ones_like(norm)
            target = F.one_hot(tcls, nc).float() * (norm * fg)[..., None]
            tbox = gt.gather(1, gi[..., None].expand(B, N, 4))
    tsum = max(target.sum().item(), 1.0)
    l_cls = F.binary_cross_entropy_with_logits(logits, target, reduction="sum") / tsum
    if fg.any():
        w = target.sum(-1)[fg]
        l_box = ((1 - ciou(torch, pred[fg], tbox[fg])) * w).sum() / tsum
    else:
        l_box = raw.sum() * 0
    return l_cls + 5.0 * l_box, l_cls.item(), l_box.item()


# --------------------------------------------------------------------------
# Evaluation


def evaluate(torch, model, imgs, gt_classes, gt_boxes, nc, batch=32):
    model.eval()
    dets = []
    with torch.no_grad():
        for s in range(0, len(imgs), batch):
            x = torch.from_numpy(imgs[s:s + batch]).float() / 255.0
            out = model(x).numpy()
            for o in out:
                dets.append(common.postprocess(o))
    gts = list(zip(gt_boxes, gt_classes))
    return common.average_precision(dets, gts, nc)


# --------------------------------------------------------------------------


def main():
    args = parse_args()
    t_start = time.time()
    deadline = t_start + args.max_minutes * 60
    import torch
    import torch.nn.functional as F
    from model import Detector, count_macs

    torch.set_num_threads(args.threads)
    random.seed(args.seed)
    np.random.seed(args.seed)
    torch.manual_seed(args.seed)
    torch.use_deterministic_algorithms(True, warn_only=True)

    W, H = args.width, args.height
    imgs, cls, bxs, names, paths = load_folders(args.data, W, H, args.threads, limit=args.limit)
    nc = len(names)
    if args.val:
        vimgs, vcls, vbxs, _, _ = load_folders(args.val, W, H, args.threads, names_ref=names)
    else:
        perm = np.random.default_rng(args.seed).permutation(len(imgs))
        nval = max(1, int(round(len(imgs) * args.val_fraction)))
        vi, ti = np.sort(perm[:nval]), np.sort(perm[nval:])
        vimgs, vcls, vbxs = imgs[vi], [cls[i] for i in vi], [bxs[i] for i in vi]
        imgs, cls, bxs = imgs[ti], [cls[i] for i in ti], [bxs[i] for i in ti]
    print(f"data: {len(imgs)} train, {len(vimgs)} val images, {nc} classes {names}, "
          f"loaded in {time.time() - t_start:.1f} s", flush=True)

    model = Detector(nc, W, H)
    nparams = sum(p.numel() for p in model.parameters())
    macs = count_macs(model, W, H)
    print(f"model: {nparams} parameters, {macs / 1e6:.1f} M MACs at {W}x{H}, "
          f"N = {model.points.shape[1]} points", flush=True)
    ema = copy.deepcopy(model).eval()
    for p in ema.parameters():
        p.requires_grad_(False)

    decay, no_decay = [], []
    for n_, p in model.named_parameters():
        (decay if p.ndim > 1 else no_decay).append(p)
    opt = torch.optim.AdamW([{"params": decay, "weight_decay": args.weight_decay},
                             {"params": no_decay, "weight_decay": 0.0}], lr=args.lr, betas=(0.9, 0.999))
    steps_per_epoch = max(1, len(imgs) // args.batch)
    total = steps_per_epoch * args.epochs
    warm = min(max(100, steps_per_epoch), total // 3)
    # EMA horizon ~5 % of the run (at least 20 steps), ramped in over the first steps
    ema_horizon = max(20.0, total / 20)
    ema_tau = max(10.0, ema_horizon / 2)

    def lr_at(it):
        if it < warm:
            return args.lr * (0.05 + 0.95 * it / warm)
        q = (it - warm) / max(1, total - warm)
        return args.lr * (0.02 + 0.98 * 0.5 * (1 + math.cos(math.pi * q)))

    gen = torch.Generator().manual_seed(args.seed)
    order_rng = np.random.default_rng(args.seed + 1)
    stem = os.path.splitext(args.out)[0]
    os.makedirs(os.path.dirname(os.path.abspath(args.out)), exist_ok=True)
    curve_path = stem + ".curve.csv"
    curve = []
    best = None  # (map50_95, epoch, state_dict, ap)
    it = 0
    eval_secs = 10.0
    stopped = False
    for epoch in range(1, args.epochs + 1):
        model.train()
        order = order_rng.permutation(len(imgs))
        t_ep = time.time()
        losses = []
        seen = 0
        for s in range(steps_per_epoch):
            if time.time() + eval_secs * 1.5 + 20 > deadline:
                stopped = True
                break
            idx = np.sort(order[s * args.batch:(s + 1) * args.batch])
            x, b, k = make_batch(torch, F, imgs, bxs, cls, idx, gen, W, H, aug=not args.no_aug,
                                 mosaic=args.mosaic)
            for g in opt.param_groups:
                g["lr"] = lr_at(it)
            raw = model.raw(x)
            loss, lc, lb = compute_loss(torch, F, model, raw, b, k, hard=not args.soft_targets)
            opt.zero_grad(set_to_none=True)
            loss.backward()
            torch.nn.utils.clip_grad_norm_(model.parameters(), 10.0)
            opt.step()
            it += 1
            d = (1 - 1 / ema_horizon) * (1 - math.exp(-it / ema_tau))
            with torch.no_grad():
                msd = model.state_dict()
                for n_, v in ema.state_dict().items():
                    if v.dtype.is_floating_point:
                        v.mul_(d).add_(msd[n_].detach(), alpha=1 - d)
                    else:
                        v.copy_(msd[n_])
            losses.append(loss.item())
            seen += len(idx)
        if seen == 0:
            break
        train_secs = time.time() - t_ep
        t_ev = time.time()
        ap, records, npos = evaluate(torch, ema, vimgs, vcls, vbxs, nc)
        eval_secs = time.time() - t_ev
        ap50 = ap[:, 0]
        m50, m5095 = float(np.nanmean(ap50)), float(np.nanmean(ap))
        elapsed = time.time() - t_start
        row = dict(epoch=epoch, seconds=round(elapsed, 1), loss=float(np.mean(losses)), map50=m50,
                   map50_95=m5095, ap50=ap50.tolist(), ap5095=np.nanmean(ap, 1).tolist(),
                   partial=stopped)
        curve.append(row)
        tag = ""
        if best is None or m5095 > best[0]:
            best = (m5095, epoch, copy.deepcopy(ema.state_dict()), ap, records, npos)
            tag = " *"
        print(f"epoch {epoch:3d}{' (partial)' if stopped else ''} | {elapsed:7.1f} s | loss {row['loss']:.4f} "
              f"| mAP50 {m50:.4f} mAP50-95 {m5095:.4f} | AP50 "
              + " ".join(f"{a:.3f}" for a in ap50)
              + f" | {seen / train_secs:.1f} img/s, eval {eval_secs:.1f} s{tag}", flush=True)
        with open(curve_path, "w") as f:
            f.write("epoch,seconds,loss,map50,map50_95," + ",".join(f"ap50_{n}" for n in names) + "\n")
            for r in curve:
                f.write(f"{r['epoch']},{r['seconds']},{r['loss']:.5f},{r['map50']:.5f},{r['map50_95']:.5f},"
                        + ",".join(f"{a:.5f}" for a in r["ap50"]) + "\n")
        if stopped:
            print(f"time cap of {args.max_minutes} min reached: stopping", flush=True)
            break

    # export the best epoch
    m5095, best_epoch, sd, ap, records, npos = best
    ema.load_state_dict(sd)
    ema.eval()
    import warnings
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        torch.onnx.export(ema, torch.zeros(1, 3, H, W), args.out, input_names=["images"],
                          output_names=["output0"], opset_version=17, dynamo=False)
    thr, f1 = common.best_f1_threshold(records, npos)
    if args.score_threshold is not None:
        thr = args.score_threshold
    side = {"width": W, "height": H, "resize": "stretch", "channels": "rgb", "scale": 1.0 / 255.0,
            "classes": names, "score_threshold": thr, "nms_iou": args.nms_iou,
            "max_detections": args.max_detections}
    with open(stem + ".detector.json", "w") as f:
        json.dump(side, f, indent=2)
        f.write("\n")
    total_secs = time.time() - t_start
    write_models_md(stem, args, names, curve, best_epoch, ap, nparams, macs, W, H, thr, f1, total_secs,
                    len(imgs), len(vimgs))
    print(f"best epoch {best_epoch}: mAP50 {np.nanmean(ap[:, 0]):.4f} mAP50-95 {m5095:.4f}; "
          f"score threshold {thr} (F1 {f1:.3f}); wrote {args.out}, {stem}.detector.json, {curve_path}, "
          f"{stem}.models.md in {total_secs / 60:.1f} min", flush=True)


def write_models_md(stem, args, names, curve, best_epoch, ap, nparams, macs, W, H, thr, f1, secs, ntrain, nval):
    base = os.path.basename(stem)
    L = [f"### {base}.onnx", ""]
    L.append(f"Tiny anchor-free detector trained from scratch by `tools/train_detector/train.py` "
             f"({nparams} parameters, {macs / 1e6:.0f} M MACs, input {W}x{H} RGB/255 stretched, "
             f"output `[1, {4 + len(names)}, N]` ultralytics v8 layout, sigmoid scores, no NMS).")
    L.append("")
    data = ", ".join(f"`{d}`" for d in args.data)
    val = ", ".join(f"`{d}`" for d in args.val) if args.val else f"seeded {args.val_fraction:.0%} hold-out"
    L.append(f"- data: {data} ({ntrain} images); validation: {val} ({nval} images)")
    if args.dataset_note:
        L.append(f"- dataset: {args.dataset_note}")
    L.append(f"- command: `python tools/train_detector/train.py --data {' '.join(args.data)}"
             + (f" --val {' '.join(args.val)}" if args.val else "")
             + f" --out {args.out} --epochs {args.epochs} --seed {args.seed} --threads {args.threads}"
             f" --max-minutes {args.max_minutes:g} --width {W} --height {H}`")
    L.append(f"- {len(curve)} epochs in {secs / 60:.1f} min; best epoch {best_epoch} (by mAP50-95); "
             f"sidecar score threshold {thr} (best F1 {f1:.3f} at IoU 0.5 on validation)")
    L.append("")
    L.append("| class | AP50 | AP50-95 |")
    L.append("|---|---|---|")
    for i, n in enumerate(names):
        L.append(f"| {n} | {ap[i, 0]:.3f} | {np.nanmean(ap[i]):.3f} |")
    L.append(f"| **mean** | {np.nanmean(ap[:, 0]):.3f} | {np.nanmean(ap):.3f} |")
    L.append("")
    L.append("| epoch | min | loss | mAP50 | mAP50-95 |")
    L.append("|---|---|---|---|---|")
    for r in curve:
        L.append(f"| {r['epoch']}{' (partial)' if r['partial'] else ''} | {r['seconds'] / 60:.1f} | "
                 f"{r['loss']:.3f} | {r['map50']:.3f} | {r['map50_95']:.3f} |")
    with open(stem + ".models.md", "w") as f:
        f.write("\n".join(L) + "\n")


if __name__ == "__main__":
    main()
