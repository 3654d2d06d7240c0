"""A tiny anchor-free detector (YOLOX/YOLOv8-like) for CPU.

Backbone of depthwise-separable blocks (BN + ReLU), a small FPN, one head
per stride (8, 16, 32). Each grid point predicts a box (centre offset from
the point and log size, both in units of the stride) and per-class scores.
`forward` returns the decoded `[B, 4 + nc, N]` tensor of the ultralytics v8
export layout: cx, cy, w, h in input pixels, then sigmoid class scores.
"""

import math

import torch
import torch.nn as nn
import torch.nn.functional as F


def conv_bn(ci, co, k=3, s=1, groups=1, act=True, pad=None):
    pad = k // 2 if pad is None else pad
    layers = [nn.Conv2d(ci, co, k, s, pad, groups=groups, bias=False), nn.BatchNorm2d(co)]
    if act:
        layers.append(nn.ReLU(inplace=True))
    return nn.Sequential(*layers)


class DWBlock(nn.Module):
    """Depthwise 3x3 + pointwise 1x1; residual when shape is kept."""

    def __init__(self, ci, co, s=1):
        super().__init__()
        self.dw = conv_bn(ci, ci, 3, s, groups=ci)
        self.pw = conv_bn(ci, co, 1, act=False)
        self.res = s == 1 and ci == co

    def forward(self, x):
        y = self.pw(self.dw(x))
        return F.relu(y + x if self.res else y)


def stage(ci, co, n):
    return nn.Sequential(DWBlock(ci, co, 2), *[DWBlock(co, co) for _ in range(n)])


class Detector(nn.Module):
    STRIDES = (8, 16, 32)

    def __init__(self, nc, width, height, widths=(16, 32, 64, 96, 128), depths=(1, 2, 2, 2), neck=64):
        super().__init__()
        self.nc, self.width, self.height = nc, width, height
        _, w1, w2, w3, w4 = widths  # widths[0] unused (stem is 4x4 stride 4 to w1)
        # patchify stem (4x4, stride 4): nothing is computed at 1/2 resolution
        self.stem = nn.Sequential(conv_bn(3, w1, 4, 4, pad=0), *[DWBlock(w1, w1) for _ in range(depths[0])])
        self.s8 = stage(w1, w2, depths[1])
        self.s16 = stage(w2, w3, depths[2])
        self.s32 = stage(w3, w4, depths[3])
        self.lat8 = conv_bn(w2, neck, 1)
        self.lat16 = conv_bn(w3, neck, 1)
        self.lat32 = conv_bn(w4, neck, 1)
        self.fuse16 = DWBlock(neck, neck)
        self.fuse8 = DWBlock(neck, neck)
        self.heads = nn.ModuleList()
        for _ in self.STRIDES:
            self.heads.append(nn.Sequential(DWBlock(neck, neck), nn.Conv2d(neck, 4 + nc, 1)))
        prior = 0.01
        for h in self.heads:
            last = h[-1]
            nn.init.normal_(last.weight, std=0.01)
            nn.init.zeros_(last.bias)
            with torch.no_grad():
                last.bias[2:4] = math.log(2.0)
                last.bias[4:] = -math.log((1 - prior) / prior)
        self._grid_shapes = None
        self._make_grids()

    def _make_grids(self):
        with torch.no_grad():
            feats = self.features(torch.zeros(1, 3, self.height, self.width))
        pts, strides = [], []
        for f, s in zip(feats, self.STRIDES):
            h, w = f.shape[-2:]
            ys, xs = torch.meshgrid(torch.arange(h), torch.arange(w), indexing="ij")
            pts.append(torch.stack([(xs.flatten() + 0.5) * s, (ys.flatten() + 0.5) * s], 0).float())
            strides.append(torch.full((h * w,), float(s)))
        # [2, N] centres in input pixels, [N] strides
        self.register_buffer("points", torch.cat(pts, 1), persistent=False)
        self.register_buffer("point_strides", torch.cat(strides), persistent=False)

    def features(self, x):
        c8 = self.s8(self.stem(x))
        c16 = self.s16(c8)
        c32 = self.s32(c16)
        p32 = self.lat32(c32)
        p16 = self.fuse16(self.lat16(c16) + F.interpolate(p32, size=c16.shape[-2:], mode="nearest"))
        p8 = self.fuse8(self.lat8(c8) + F.interpolate(p16, size=c8.shape[-2:], mode="nearest"))
        return [p8, p16, p32]

    def raw(self, x):
        """[B, 4 + nc, N] logits: dx, dy, log w, log h (stride units), class logits."""
        feats = self.features(x)
        return torch.cat([h(f).flatten(2) for h, f in zip(self.heads, feats)], 2)

    def decode_boxes(self, raw):
        s = self.point_strides
        cxcy = self.points + raw[:, 0:2] * s
        wh = torch.exp(raw[:, 2:4].clamp(-6.0, 6.0)) * s
        return torch.cat([cxcy, wh], 1)

    def forward(self, x):
        r = self.raw(x)
        return torch.cat([self.decode_boxes(r), torch.sigmoid(r[:, 4:])], 1)


def count_macs(model, width, height):
    """Multiply-accumulates of the convolutions for one image."""
    macs = [0]

    def hook(m, inp, out):
        k = m.kernel_size[0] * m.kernel_size[1]
        macs[0] += out.numel() * (m.in_channels // m.groups) * k

    hs = [m.register_forward_hook(hook) for m in model.modules() if isinstance(m, nn.Conv2d)]
    with torch.no_grad():
        model.eval()
        model(torch.zeros(1, 3, height, width))
    for h in hs:
        h.remove()
    return macs[0]
