"""Detection metrics: PASCAL VOC 2012 all-point AP, 11-point AP, and COCO mAP@[.5:.95].

VOC matching (METHOD.md, as the VOC devkit): per class, detections of all images sorted by
decreasing confidence (ties keep image order, then file order: a stable sort); each detection
takes the ground-truth box of its image and class with the highest IoU; it is a true positive
when that IoU is at least the threshold and that box is not yet matched, otherwise a false
positive (a duplicate). IoU is computed on continuous coordinates (no VOC "+1 pixel").
"""

from __future__ import annotations

import contextlib
import io
import logging
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from doorlog.detect.classes import CLASS_NAMES
from doorlog.detect.data import LabelError, Labels, parse_label_file, rel_to_xyxy
from doorlog.errors import DoorlogError

log = logging.getLogger(__name__)


def iou_matrix(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """IoU of xyxy boxes ``a (N, 4)`` x ``b (M, 4)`` -> ``(N, M)``."""
    a = np.asarray(a, np.float64).reshape(-1, 4)
    b = np.asarray(b, np.float64).reshape(-1, 4)
    lt = np.maximum(a[:, None, :2], b[None, :, :2])
    rb = np.minimum(a[:, None, 2:], b[None, :, 2:])
    inter = np.clip(rb - lt, 0, None).prod(-1)
    aa = np.clip(a[:, 2:] - a[:, :2], 0, None).prod(-1)
    ab = np.clip(b[:, 2:] - b[:, :2], 0, None).prod(-1)
    union = aa[:, None] + ab[None, :] - inter
    return np.where(union > 0, inter / np.where(union > 0, union, 1), 0.0)


@dataclass
class ImageBoxes:
    """Ground truth or detections of one image: xyxy ``boxes (K, 4)``, ``classes (K,)`` and
    ``scores (K,)`` (ignored for ground truth); ground truth may flag boxes ``difficult (K,)``
    (VOC: a detection matching one is neither a hit nor a miss; empty: none is)."""

    boxes: np.ndarray
    classes: np.ndarray
    scores: np.ndarray = field(default_factory=lambda: np.zeros(0, np.float32))
    difficult: np.ndarray = field(default_factory=lambda: np.zeros(0, bool))

    def difficult_mask(self) -> np.ndarray:
        d = np.asarray(self.difficult, bool)
        return d if len(d) == len(self.boxes) else np.zeros(len(self.boxes), bool)

    @staticmethod
    def from_labels(lab: Labels) -> ImageBoxes:
        """Relative YOLO labels -> boxes in the unit square."""
        return ImageBoxes(rel_to_xyxy(lab.boxes, 1, 1), lab.classes.copy(), lab.conf.copy())


@dataclass
class ClassResult:
    """One class: all-point AP, 11-point AP, number of ground-truth boxes, and the PR curve."""

    ap: float
    ap11: float
    n_gt: int
    precision: np.ndarray
    recall: np.ndarray
    scores: np.ndarray


def match_detections(
    gts: list[ImageBoxes], dets: list[ImageBoxes], cls: int, iou_thr: float
) -> tuple[np.ndarray, np.ndarray, int]:
    """VOC matching for class ``cls``; returns (scores sorted decreasing, TP flags, n_gt).
    Detections whose best match is a ``difficult`` truth box are dropped (neither TP nor FP),
    and difficult boxes do not count in ``n_gt``."""
    n_gt = 0
    gt_per_img, hard_per_img = [], []
    for g in gts:
        m = g.classes == cls
        gt_per_img.append(g.boxes[m])
        hard_per_img.append(g.difficult_mask()[m])
        n_gt += int((~hard_per_img[-1]).sum())
    all_scores, all_img, all_box = [], [], []
    for i, d in enumerate(dets):
        m = d.classes == cls
        if m.any():
            all_scores.append(d.scores[m])
            all_box.append(d.boxes[m])
            all_img.append(np.full(int(m.sum()), i))
    if not all_scores:
        return np.zeros(0), np.zeros(0, bool), n_gt
    scores = np.concatenate(all_scores).astype(np.float64)
    img = np.concatenate(all_img)
    box = np.concatenate(all_box)
    order = np.argsort(-scores, kind="stable")
    scores, img, box = scores[order], img[order], box[order]
    tp = np.zeros(len(scores), bool)
    keep = np.ones(len(scores), bool)
    matched = [np.zeros(len(g), bool) for g in gt_per_img]
    ious_cache: dict[int, np.ndarray] = {}
    img_pos: dict[int, int] = {}
    # IoUs per image, computed once, rows in the sorted order of that image's detections
    for i in np.unique(img):
        sel = np.nonzero(img == i)[0]
        ious_cache[int(i)] = iou_matrix(box[sel], gt_per_img[int(i)])
        img_pos[int(i)] = 0
    for k in range(len(scores)):
        i = int(img[k])
        row = ious_cache[i][img_pos[i]]
        img_pos[i] += 1
        if row.size == 0:
            continue
        j = int(np.argmax(row))
        if row[j] >= iou_thr and hard_per_img[i][j]:
            keep[k] = False
        elif row[j] >= iou_thr and not matched[i][j]:
            tp[k] = True
            matched[i][j] = True
    return scores[keep], tp[keep], n_gt


def pr_curve(tp: np.ndarray, n_gt: int) -> tuple[np.ndarray, np.ndarray]:
    """Cumulative precision and recall along the sorted detections."""
    ctp = np.cumsum(tp)
    cfp = np.cumsum(~tp)
    recall = ctp / max(n_gt, 1)
    precision = ctp / np.maximum(ctp + cfp, 1)
    return precision, recall


def ap_all_point(precision: np.ndarray, recall: np.ndarray) -> float:
    """VOC 2010+ AP: area under the PR curve with precision made non-increasing from the right."""
    mrec = np.concatenate(([0.0], recall, [1.0]))
    mpre = np.concatenate(([0.0], precision, [0.0]))
    for i in range(len(mpre) - 2, -1, -1):
        mpre[i] = max(mpre[i], mpre[i + 1])
    idx = np.nonzero(mrec[1:] != mrec[:-1])[0]
    return float(np.sum((mrec[idx + 1] - mrec[idx]) * mpre[idx + 1]))


def ap_11_point(precision: np.ndarray, recall: np.ndarray) -> float:
    """VOC 2007 11-point AP: mean of the max precision at recall >= 0, 0.1, ..., 1."""
    total = 0.0
    for t in np.linspace(0, 1, 11):
        m = recall >= t - 1e-12
        total += float(precision[m].max()) if m.any() else 0.0
    return total / 11.0


def ap_101_point(precision: np.ndarray, recall: np.ndarray) -> float:
    """COCO-style AP: mean interpolated precision at recall 0, 0.01, ..., 1 (as pycocotools)."""
    if len(precision) == 0:
        return 0.0
    mpre = np.maximum.accumulate(np.asarray(precision, np.float64)[::-1])[::-1]
    idx = np.searchsorted(recall, np.linspace(0, 1, 101), side="left")
    q = np.where(idx < len(mpre), mpre[np.minimum(idx, len(mpre) - 1)], 0.0)
    return float(q.mean())


def evaluate_class(
    gts: list[ImageBoxes], dets: list[ImageBoxes], cls: int, iou_thr: float = 0.5
) -> ClassResult:
    """AP of one class over matched lists of images (``gts[i]`` and ``dets[i]`` same image)."""
    scores, tp, n_gt = match_detections(gts, dets, cls, iou_thr)
    precision, recall = pr_curve(tp, n_gt)
    if n_gt == 0:
        return ClassResult(0.0, 0.0, 0, precision, recall, scores)
    return ClassResult(
        ap_all_point(precision, recall),
        ap_11_point(precision, recall),
        n_gt,
        precision,
        recall,
        scores,
    )


@dataclass
class EvalResult:
    """Per class results (classes with ground truth only), VOC mAP and COCO mAP@[.5:.95]."""

    iou: float
    classes: dict[str, ClassResult]
    mAP: float
    coco_mAP: float | None = None

    def to_json(self) -> dict:
        """The ``doorlog evaluate --json`` object (fractions)."""
        return {
            "iou": float(self.iou),
            "classes": {
                n: {"ap": float(r.ap), "ap11": float(r.ap11), "n_gt": int(r.n_gt)}
                for n, r in self.classes.items()
            },
            "mAP": float(self.mAP),
            "coco_mAP": float(self.coco_mAP) if self.coco_mAP is not None else float("nan"),
        }


def evaluate(
    gts: list[ImageBoxes],
    dets: list[ImageBoxes],
    class_names: list[str] | tuple[str, ...] = CLASS_NAMES,
    iou_thr: float = 0.5,
    coco: bool = True,
) -> EvalResult:
    """VOC AP per class with ground truth, their mean, and (``coco``) COCO mAP via pycocotools."""
    if len(gts) != len(dets):
        raise ValueError("gts and dets must list the same images")
    res = {}
    for c, name in enumerate(class_names):
        r = evaluate_class(gts, dets, c, iou_thr)
        if r.n_gt > 0:
            res[name] = r
    m = float(np.mean([r.ap for r in res.values()])) if res else 0.0
    cm = coco_map(gts, dets, len(class_names)) if coco else None
    return EvalResult(iou_thr, res, m, cm)


def coco_map(
    gts: list[ImageBoxes],
    dets: list[ImageBoxes],
    num_classes: int,
    iou_thrs: list[float] | None = None,
    scale: float = 1000.0,
) -> float:
    """COCO mAP (101-point, area "all", every detection kept) with pycocotools.

    Boxes in the unit square are scaled by ``scale``; IoU does not depend on it. Classes without
    ground truth are left out, as pycocotools does. ``iou_thrs`` defaults to 0.5:0.05:0.95.
    """
    from pycocotools.coco import COCO
    from pycocotools.cocoeval import COCOeval

    images = [{"id": i + 1, "width": scale, "height": scale} for i in range(len(gts))]
    anns, k = [], 1
    for i, g in enumerate(gts):
        for b, c in zip(g.boxes, g.classes, strict=True):
            x1, y1, x2, y2 = (float(v) * scale for v in b)
            anns.append(
                {
                    "id": k,
                    "image_id": i + 1,
                    "category_id": int(c) + 1,
                    "bbox": [x1, y1, x2 - x1, y2 - y1],
                    "area": (x2 - x1) * (y2 - y1),
                    "iscrowd": 0,
                }
            )
            k += 1
    if not anns:
        return 0.0
    results = []
    for i, d in enumerate(dets):
        for b, c, s in zip(d.boxes, d.classes, d.scores, strict=True):
            x1, y1, x2, y2 = (float(v) * scale for v in b)
            results.append(
                {
                    "image_id": i + 1,
                    "category_id": int(c) + 1,
                    "bbox": [x1, y1, x2 - x1, y2 - y1],
                    "score": float(s),
                }
            )
    with contextlib.redirect_stdout(io.StringIO()):
        cg = COCO()
        cg.dataset = {
            "images": images,
            "annotations": anns,
            "categories": [{"id": c + 1} for c in range(num_classes)],
        }
        cg.createIndex()
        if not results:
            return 0.0
        cd = cg.loadRes(results)
        ev = COCOeval(cg, cd, "bbox")
        if iou_thrs is not None:
            ev.params.iouThrs = np.asarray(iou_thrs, np.float64)
        max_per_img = max([len(d.scores) for d in dets] + [1])
        ev.params.maxDets = [1, 10, max(100, max_per_img)]
        ev.evaluate()
        ev.accumulate()
    prec = ev.eval["precision"][:, :, :, 0, -1]  # T, R, K at area all, largest maxDets
    per_class = []
    for kk in range(prec.shape[2]):
        p = prec[:, :, kk]
        if (p > -1).any():
            per_class.append(p[p > -1].mean())
    return float(np.mean(per_class)) if per_class else 0.0


#: predictions whose lowest score is at least this were cut at a working threshold (0.25), not
#: the near-zero one mAP needs
THRESHOLDED_SCORE = 0.1


def load_folder_pair(
    labels_dir: str | Path, pred_dir: str | Path, num_classes: int
) -> tuple[list[str], list[ImageBoxes], list[ImageBoxes], list[str]]:
    """Read ``labels_dir/NAME.txt`` (ground truth) and ``pred_dir/NAME.txt`` (``class cx cy w h
    conf``). A label file without a prediction file is an image without detections; prediction
    files without a label file are ignored with a warning. Returns names, gts, dets, warnings.
    """
    labels_dir, pred_dir = Path(labels_dir), Path(pred_dir)
    if (labels_dir / "labels").is_dir():
        labels_dir = labels_dir / "labels"
    if not labels_dir.is_dir():
        raise DoorlogError(f"labels folder {labels_dir} does not exist")
    if not pred_dir.is_dir():
        raise DoorlogError(f"prediction folder {pred_dir} does not exist")
    label_files = sorted(labels_dir.glob("*.txt"))
    if not label_files:
        raise DoorlogError(f"no label files (*.txt) in {labels_dir}")
    pred_files = {p.stem: p for p in pred_dir.glob("*.txt")}
    warnings: list[str] = []
    if not pred_files:
        warnings.append(
            f"prediction folder {pred_dir} has no .txt files: every image has no detections"
        )
    names, gts, dets = [], [], []
    for lf in label_files:
        lab, w = parse_label_file(lf, num_classes)
        warnings += w
        names.append(lf.stem)
        gts.append(ImageBoxes.from_labels(lab))
        pf = pred_files.pop(lf.stem, None)
        if pf is None:
            dets.append(ImageBoxes.from_labels(Labels.empty()))
            continue
        try:
            pl, w = parse_label_file(pf, num_classes, with_conf=True)
        except LabelError as exc:
            raise LabelError(f"bad prediction file: {exc}") from exc
        warnings += w
        dets.append(ImageBoxes.from_labels(pl))
    if pred_files:
        warnings.append(f"{len(pred_files)} prediction files have no label file and are ignored")
    scores = [float(d.scores.min()) for d in dets if len(d.scores)]
    if scores and min(scores) >= THRESHOLDED_SCORE:
        warnings.append(
            f"the lowest prediction score is {min(scores):.3f}: the predictions look cut at a "
            "score threshold, which lowers AP (for mAP detect with --conf 0.001)"
        )
    return names, gts, dets, warnings


def save_pr_plots(result: EvalResult, out_dir: str | Path) -> list[Path]:
    """One PR-curve PNG per class (``pr_NAME.png``); returns the paths."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from doorlog.util.atomic import atomic_path

    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    paths = []
    for name, r in result.classes.items():
        fig, ax = plt.subplots(figsize=(4.5, 4))
        if len(r.recall):
            mpre = np.maximum.accumulate(r.precision[::-1])[::-1]
            ax.plot(r.recall, r.precision, lw=0.8, alpha=0.5, label="precision")
            ax.plot(r.recall, mpre, lw=1.5, label="interpolated")
            ax.legend(loc="lower left")
        ax.set(xlim=(0, 1), ylim=(0, 1.02), xlabel="recall", ylabel="precision")
        ax.set_title(f"{name}: AP {r.ap:.3f} (n_gt {r.n_gt})")
        fig.tight_layout()
        p = out_dir / f"pr_{name}.png"
        with atomic_path(p) as tmp:
            fig.savefig(tmp, format="png", dpi=100)
        plt.close(fig)
        paths.append(p)
    return paths
