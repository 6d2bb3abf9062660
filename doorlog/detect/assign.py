"""Task-aligned label assignment (TOOD / YOLOv8 style) with a centre radius for small boxes.

Candidates of a ground-truth box are grid points inside it or within ``center_radius`` strides of
its centre (so a small handle still gets several points); among them the ``topk`` with the highest
alignment ``score ** alpha * iou ** beta`` are positives. A point claimed by several boxes keeps
the one it overlaps most. Class targets are the alignment, normalised per box to its best IoU,
that best IoU raised to at least ``iou_floor``: without it small boxes, whose predicted boxes
overlap them poorly early on, get weak class and box targets and stay unlearnt (handles).
"""

from __future__ import annotations

from dataclasses import dataclass

import torch


def box_iou_pairwise(a: torch.Tensor, b: torch.Tensor, eps: float = 1e-7) -> torch.Tensor:
    """IoU of xyxy boxes broadcast over leading dims: ``a (..., 4)``, ``b (..., 4)`` -> ``(...)``."""
    lt = torch.maximum(a[..., :2], b[..., :2])
    rb = torch.minimum(a[..., 2:], b[..., 2:])
    inter = (rb - lt).clamp(min=0).prod(-1)
    area_a = (a[..., 2:] - a[..., :2]).clamp(min=0).prod(-1)
    area_b = (b[..., 2:] - b[..., :2]).clamp(min=0).prod(-1)
    return inter / (area_a + area_b - inter + eps)


@dataclass
class Assignment:
    """Per grid point: foreground mask ``(B, A)``, target boxes ``(B, A, 4)``, class targets
    ``(B, A, C)`` (soft, in [0, 1])."""

    fg: torch.Tensor
    boxes: torch.Tensor
    scores: torch.Tensor


@torch.no_grad()
def assign(
    pred_scores: torch.Tensor,
    pred_boxes: torch.Tensor,
    points: torch.Tensor,
    strides: torch.Tensor,
    gt_labels: torch.Tensor,
    gt_boxes: torch.Tensor,
    gt_mask: torch.Tensor,
    topk: int = 10,
    center_radius: float = 2.5,
    alpha: float = 0.5,
    beta: float = 6.0,
    iou_floor: float = 0.0,
) -> Assignment:
    """Assign ground truth to grid points.

    ``pred_scores (B, A, C)`` sigmoid scores, ``pred_boxes (B, A, 4)`` xyxy, ``points (A, 2)``,
    ``strides (A,)``, ``gt_labels (B, M)`` long, ``gt_boxes (B, M, 4)`` xyxy, ``gt_mask (B, M)``.
    """
    b, a, c = pred_scores.shape
    m = gt_boxes.shape[1]
    device = pred_scores.device
    if m == 0 or not bool(gt_mask.any()):
        return Assignment(
            torch.zeros(b, a, dtype=torch.bool, device=device),
            torch.zeros(b, a, 4, device=device),
            torch.zeros(b, a, c, device=device),
        )
    px, py = points[:, 0].view(1, 1, a), points[:, 1].view(1, 1, a)
    x1, y1, x2, y2 = (gt_boxes[..., i].unsqueeze(-1) for i in range(4))  # (B, M, 1)
    inside = (px > x1) & (px < x2) & (py > y1) & (py < y2)
    cx, cy = (x1 + x2) / 2, (y1 + y2) / 2
    r = center_radius * strides.view(1, 1, a)
    near = ((px - cx).abs() < r) & ((py - cy).abs() < r)
    cand = (inside | near) & gt_mask.unsqueeze(-1)  # (B, M, A)

    ious = box_iou_pairwise(gt_boxes.unsqueeze(2), pred_boxes.unsqueeze(1)).clamp(min=0)  # B,M,A
    lbl = gt_labels.clamp(min=0).unsqueeze(-1).expand(b, m, a)
    cls_score = pred_scores.permute(0, 2, 1).gather(1, lbl)  # (B, M, A)
    align = cls_score.pow(alpha) * ious.pow(beta)
    align = torch.where(cand, align, torch.zeros_like(align))
    k = min(topk, a)
    # rank candidates by alignment; ties among zero scores fall back to the IoU order
    rank_key = align + 1e-9 * ious + 1e-12 * cand.float()
    top_idx = rank_key.topk(k, dim=-1).indices
    is_top = torch.zeros_like(cand).scatter_(-1, top_idx, True)
    pos = is_top & cand  # (B, M, A)

    # a point claimed by several boxes keeps the one with the highest IoU
    multi = pos.sum(1, keepdim=True) > 1
    if bool(multi.any()):
        best = torch.where(pos, ious, torch.full_like(ious, -1.0)).argmax(1, keepdim=True)
        keep = torch.zeros_like(pos).scatter_(1, best, True)
        pos = torch.where(multi.expand_as(pos), pos & keep, pos)
    fg = pos.any(1)  # (B, A)
    gt_idx = pos.float().argmax(1)  # (B, A)
    tgt_boxes = gt_boxes.gather(1, gt_idx.unsqueeze(-1).expand(b, a, 4))
    tgt_lbl = gt_labels.gather(1, gt_idx).clamp(min=0)

    align = align * pos
    max_align = align.amax(-1, keepdim=True)
    max_iou = (ious * pos).amax(-1, keepdim=True).clamp(min=iou_floor) * pos.any(-1, keepdim=True)
    norm = (align * max_iou / (max_align + 1e-9)).amax(1)  # (B, A)
    scores = torch.zeros(b, a, c, device=device)
    scores.scatter_(2, tgt_lbl.unsqueeze(-1), norm.unsqueeze(-1))
    scores = scores * fg.unsqueeze(-1)
    return Assignment(fg, tgt_boxes, scores)
