"""Detection loss: BCE on soft (IoU-aware) class targets + CIoU on assigned boxes."""

from __future__ import annotations

import math

import torch
from torch.nn import functional as F

from doorlog.detect.assign import assign
from doorlog.detect.config import TrainConfig
from doorlog.detect.model import decode_boxes


def ciou(a: torch.Tensor, b: torch.Tensor, eps: float = 1e-7) -> torch.Tensor:
    """Complete IoU of matching xyxy boxes ``(..., 4)``."""
    w1, h1 = a[..., 2] - a[..., 0], (a[..., 3] - a[..., 1]).clamp(min=eps)
    w2, h2 = b[..., 2] - b[..., 0], (b[..., 3] - b[..., 1]).clamp(min=eps)
    inter = (torch.minimum(a[..., 2], b[..., 2]) - torch.maximum(a[..., 0], b[..., 0])).clamp(
        min=0
    ) * (torch.minimum(a[..., 3], b[..., 3]) - torch.maximum(a[..., 1], b[..., 1])).clamp(min=0)
    union = w1 * h1 + w2 * h2 - inter + eps
    iou = inter / union
    cw = torch.maximum(a[..., 2], b[..., 2]) - torch.minimum(a[..., 0], b[..., 0])
    ch = torch.maximum(a[..., 3], b[..., 3]) - torch.minimum(a[..., 1], b[..., 1])
    c2 = cw**2 + ch**2 + eps
    rho2 = (
        (b[..., 0] + b[..., 2] - a[..., 0] - a[..., 2]) ** 2
        + (b[..., 1] + b[..., 3] - a[..., 1] - a[..., 3]) ** 2
    ) / 4
    v = (4 / math.pi**2) * (torch.atan(w2 / h2) - torch.atan(w1 / h1)).pow(2)
    with torch.no_grad():
        alpha = v / (v - iou + (1 + eps))
    return iou - (rho2 / c2 + v * alpha)


class DetectionLoss:
    """Callable: ``loss(raw (B, A, 4 + C), targets, img_hw) -> (total, parts)``.

    ``targets`` is ``(K, 6)``: image index, class, x1, y1, x2, y2 in input pixels.
    """

    def __init__(self, num_classes: int, strides: list[int], cfg: TrainConfig) -> None:
        self.nc = num_classes
        self.strides = strides
        self.cfg = cfg
        self._cache: dict[tuple[int, int], tuple[torch.Tensor, torch.Tensor]] = {}

    def _anchors(self, h: int, w: int) -> tuple[torch.Tensor, torch.Tensor]:
        from doorlog.detect.model import make_anchors

        if (h, w) not in self._cache:
            self._cache[(h, w)] = make_anchors(h, w, self.strides)
        return self._cache[(h, w)]

    def __call__(
        self, raw: torch.Tensor, targets: torch.Tensor, hw: tuple[int, int]
    ) -> tuple[torch.Tensor, dict[str, float]]:
        b = raw.shape[0]
        points, strides = self._anchors(*hw)
        dist, logits = raw[..., :4], raw[..., 4:]
        pboxes = decode_boxes(dist, points)
        counts = torch.bincount(targets[:, 0].long(), minlength=b) if len(targets) else None
        m = int(counts.max()) if counts is not None else 0
        gt_boxes = torch.zeros(b, m, 4)
        gt_labels = torch.zeros(b, m, dtype=torch.long)
        gt_mask = torch.zeros(b, m, dtype=torch.bool)
        if m:
            order = torch.argsort(targets[:, 0], stable=True)
            t = targets[order]
            img = t[:, 0].long()
            starts = torch.cumsum(counts, 0) - counts
            slot = torch.arange(len(t)) - starts[img]
            gt_boxes[img, slot] = t[:, 2:6]
            gt_labels[img, slot] = t[:, 1].long()
            gt_mask[img, slot] = True
        c = self.cfg
        asg = assign(
            logits.detach().sigmoid(),
            pboxes.detach(),
            points,
            strides,
            gt_labels,
            gt_boxes,
            gt_mask,
            topk=c.topk,
            center_radius=c.center_radius,
            alpha=c.align_alpha,
            beta=c.align_beta,
            iou_floor=c.target_iou_floor,
        )
        norm = max(asg.scores.sum().item(), 1.0)
        loss_cls = F.binary_cross_entropy_with_logits(logits, asg.scores, reduction="sum") / norm
        if asg.fg.any():
            w = asg.scores.sum(-1)[asg.fg]
            iou = ciou(pboxes[asg.fg], asg.boxes[asg.fg])
            loss_box = ((1.0 - iou) * w).sum() / norm
        else:
            loss_box = pboxes.sum() * 0.0
        total = (c.box_gain * loss_box + c.cls_gain * loss_cls) * b
        return total, {"box": float(loss_box.detach()), "cls": float(loss_cls.detach())}
