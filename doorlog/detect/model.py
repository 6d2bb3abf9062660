"""A small anchor-free one-stage detector (CSP backbone, PAN neck, decoupled head).

Outputs, per image, one row per grid point of strides 8/16/32: four box distances (left, top,
right, bottom, in pixels of the network input) and one logit per class.
"""

from __future__ import annotations

import math

import torch
from torch import nn

from doorlog.detect.anchors import anchor_grid
from doorlog.detect.config import ModelConfig


class Conv(nn.Module):
    """Conv2d + BatchNorm + SiLU."""

    def __init__(self, c1: int, c2: int, k: int = 3, s: int = 1) -> None:
        super().__init__()
        self.conv = nn.Conv2d(c1, c2, k, s, k // 2, bias=False)
        self.bn = nn.BatchNorm2d(c2, eps=1e-3, momentum=0.03)
        self.act = nn.SiLU(inplace=True)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return self.act(self.bn(self.conv(x)))


class Bottleneck(nn.Module):
    """Two 3x3 convolutions with an optional residual."""

    def __init__(self, c: int, shortcut: bool = True) -> None:
        super().__init__()
        self.cv1 = Conv(c, c, 3)
        self.cv2 = Conv(c, c, 3)
        self.add = shortcut

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        y = self.cv2(self.cv1(x))
        return x + y if self.add else y


class C2f(nn.Module):
    """CSP block: split, ``n`` bottlenecks on one half, concatenate every intermediate."""

    def __init__(self, c1: int, c2: int, n: int = 1, shortcut: bool = True) -> None:
        super().__init__()
        self.c = c2 // 2
        self.cv1 = Conv(c1, 2 * self.c, 1)
        self.cv2 = Conv((2 + n) * self.c, c2, 1)
        self.m = nn.ModuleList(Bottleneck(self.c, shortcut) for _ in range(n))

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        y = list(self.cv1(x).chunk(2, 1))
        for m in self.m:
            y.append(m(y[-1]))
        return self.cv2(torch.cat(y, 1))


class SPPF(nn.Module):
    """Spatial pyramid pooling (fast): three chained 5x5 max-pools."""

    def __init__(self, c1: int, c2: int) -> None:
        super().__init__()
        c_ = c1 // 2
        self.cv1 = Conv(c1, c_, 1)
        self.cv2 = Conv(c_ * 4, c2, 1)
        self.m = nn.MaxPool2d(5, 1, 2)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        x = self.cv1(x)
        y1 = self.m(x)
        y2 = self.m(y1)
        return self.cv2(torch.cat((x, y1, y2, self.m(y2)), 1))


class Detector(nn.Module):
    """Backbone (strides 2..32), PAN neck (P3-P5), decoupled box / class head per level.

    ``forward`` returns ``(N, A, 4 + nc)``: ltrb distances (pixels, >= 0) and class logits, for the
    ``A`` grid points listed by :meth:`anchor_points` in the same order.
    """

    def __init__(self, num_classes: int, cfg: ModelConfig | None = None) -> None:
        super().__init__()
        cfg = cfg or ModelConfig()
        w, d = cfg.widths, cfg.depths
        if len(w) != 5 or len(d) != 4 or list(cfg.strides) != [8, 16, 32]:
            raise ValueError("model config needs 5 widths, 4 depths and strides [8, 16, 32]")
        self.nc = num_classes
        self.strides = list(cfg.strides)
        self.stem = nn.Sequential(
            Conv(3, w[0], 3, 2), Conv(w[0], w[1], 3, 2), C2f(w[1], w[1], d[0])
        )
        self.s3 = nn.Sequential(Conv(w[1], w[2], 3, 2), C2f(w[2], w[2], d[1]))
        self.s4 = nn.Sequential(Conv(w[2], w[3], 3, 2), C2f(w[3], w[3], d[2]))
        self.s5 = nn.Sequential(Conv(w[3], w[4], 3, 2), C2f(w[4], w[4], d[3]), SPPF(w[4], w[4]))
        self.up = nn.Upsample(scale_factor=2, mode="nearest")
        self.td4 = C2f(w[4] + w[3], w[3], 1, False)
        self.td3 = C2f(w[3] + w[2], w[2], 1, False)
        self.dn3 = Conv(w[2], w[2], 3, 2)
        self.bu4 = C2f(w[2] + w[3], w[3], 1, False)
        self.dn4 = Conv(w[3], w[3], 3, 2)
        self.bu5 = C2f(w[3] + w[4], w[4], 1, False)
        hw = cfg.head_width
        chans = (w[2], w[3], w[4])
        cc = max(hw, min(num_classes * 4, 128))
        self.box_head = nn.ModuleList(
            nn.Sequential(Conv(c, hw, 3), Conv(hw, hw, 3), nn.Conv2d(hw, 4, 1)) for c in chans
        )
        self.cls_head = nn.ModuleList(
            nn.Sequential(Conv(c, cc, 3), Conv(cc, cc, 3), nn.Conv2d(cc, num_classes, 1))
            for c in chans
        )
        self._init_bias()

    def _init_bias(self) -> None:
        for head in self.cls_head:
            nn.init.constant_(head[-1].bias, -math.log((1 - 0.01) / 0.01))
        for head in self.box_head:
            nn.init.constant_(head[-1].bias, 1.0)

    def features(self, x: torch.Tensor) -> list[torch.Tensor]:
        """Neck outputs at strides 8, 16, 32."""
        c2 = self.stem(x)
        p3 = self.s3(c2)
        p4 = self.s4(p3)
        p5 = self.s5(p4)
        t4 = self.td4(torch.cat((self.up(p5), p4), 1))
        t3 = self.td3(torch.cat((self.up(t4), p3), 1))
        b4 = self.bu4(torch.cat((self.dn3(t3), t4), 1))
        b5 = self.bu5(torch.cat((self.dn4(b4), p5), 1))
        return [t3, b4, b5]

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        outs = []
        for i, f in enumerate(self.features(x)):
            box = nn.functional.softplus(self.box_head[i](f)) * self.strides[i]
            cls = self.cls_head[i](f)
            outs.append(torch.cat((box, cls), 1).flatten(2))
        return torch.cat(outs, 2).permute(0, 2, 1)

    def anchor_points(self, h: int, w: int) -> tuple[torch.Tensor, torch.Tensor]:
        """Grid-cell centres ``(A, 2)`` in input pixels and their strides ``(A,)``."""
        return make_anchors(h, w, self.strides)


def make_anchors(h: int, w: int, strides: list[int]) -> tuple[torch.Tensor, torch.Tensor]:
    """Cell centres ``(A, 2)`` (x, y) and strides ``(A,)`` for an ``h x w`` input
    (:func:`doorlog.detect.anchors.anchor_grid` as tensors)."""
    pts, strs = anchor_grid(h, w, strides)
    return torch.from_numpy(pts), torch.from_numpy(strs)


def decode_boxes(dist: torch.Tensor, points: torch.Tensor) -> torch.Tensor:
    """ltrb distances ``(..., A, 4)`` + points ``(A, 2)`` -> xyxy boxes."""
    return torch.cat((points - dist[..., :2], points + dist[..., 2:]), -1)


def count_parameters(model: nn.Module) -> int:
    """Number of parameters."""
    return sum(p.numel() for p in model.parameters())
