"""YOLO txt datasets: reading and checking labels, deterministic split, augmentation, batches.

A dataset folder holds ``images/NAME.(jpg|png|...)`` and ``labels/NAME.txt`` with lines
``class cx cy w h`` relative to the image size. Images without a label file have no objects.
"""

from __future__ import annotations

import hashlib
import logging
import math
from dataclasses import dataclass, field
from pathlib import Path

import cv2
import numpy as np

from doorlog.errors import DoorlogError

log = logging.getLogger(__name__)

IMAGE_EXTS = (".jpg", ".jpeg", ".png", ".bmp", ".webp", ".tif", ".tiff")
PAD_VALUE = 114


class LabelError(DoorlogError):
    """A label file has lines that are not ``class cx cy w h`` with valid values."""


@dataclass
class Labels:
    """Boxes of one image: ``classes (K,)`` int, ``boxes (K, 4)`` relative cx cy w h, and
    ``conf (K,)`` (1.0 for ground truth)."""

    classes: np.ndarray
    boxes: np.ndarray
    conf: np.ndarray

    @staticmethod
    def empty() -> Labels:
        return Labels(np.zeros(0, np.int64), np.zeros((0, 4), np.float32), np.zeros(0, np.float32))


def parse_label_file(
    path: str | Path, num_classes: int | None = None, with_conf: bool = False
) -> tuple[Labels, list[str]]:
    """Read one YOLO label file; returns the labels and warnings (``file:line: ...``).

    Malformed lines (wrong field count, not numbers, unknown class id, non-positive or
    non-finite size, box wholly outside the image) raise :class:`LabelError` naming file and line.
    Boxes partly outside the image are clipped to it, with a warning. With ``with_conf`` a sixth
    column (confidence) is read (prediction files); otherwise it is an error.
    """
    path = Path(path)
    try:
        text = path.read_text(encoding="utf-8")
    except (OSError, UnicodeDecodeError) as exc:
        raise LabelError(f"cannot read label file {path}: {exc}") from exc
    classes, boxes, confs, warnings, errors = [], [], [], [], []
    for lineno, line in enumerate(text.splitlines(), 1):
        parts = line.split()
        if not parts or parts[0].startswith("#"):
            continue
        where = f"{path}:{lineno}"
        allowed = (5, 6) if with_conf else (5,)
        if len(parts) not in allowed:
            errors.append(
                f"{where}: expected {' or '.join(map(str, allowed))} fields, got {len(parts)}"
            )
            continue
        try:
            vals = [float(p) for p in parts]
        except ValueError:
            errors.append(f"{where}: not a number in {line.strip()!r}")
            continue
        if not all(math.isfinite(v) for v in vals):
            errors.append(f"{where}: non-finite value in {line.strip()!r}")
            continue
        c = vals[0]
        if c != int(c) or c < 0 or (num_classes is not None and c >= num_classes):
            errors.append(f"{where}: invalid class id {parts[0]!r}")
            continue
        cx, cy, w, h = vals[1:5]
        if w <= 0 or h <= 0:
            errors.append(f"{where}: box width and height must be positive")
            continue
        x1, y1, x2, y2 = cx - w / 2, cy - h / 2, cx + w / 2, cy + h / 2
        if x2 <= 0 or y2 <= 0 or x1 >= 1 or y1 >= 1:
            errors.append(f"{where}: box lies outside the image")
            continue
        if x1 < -1e-6 or y1 < -1e-6 or x2 > 1 + 1e-6 or y2 > 1 + 1e-6:
            warnings.append(f"{where}: box extends outside the image, clipped")
            x1, y1, x2, y2 = max(x1, 0.0), max(y1, 0.0), min(x2, 1.0), min(y2, 1.0)
            cx, cy, w, h = (x1 + x2) / 2, (y1 + y2) / 2, x2 - x1, y2 - y1
        classes.append(int(c))
        boxes.append((cx, cy, w, h))
        confs.append(vals[5] if len(vals) == 6 else 1.0)
    if errors:
        more = f" (and {len(errors) - 10} more)" if len(errors) > 10 else ""
        raise LabelError("bad label lines:\n  " + "\n  ".join(errors[:10]) + more)
    if not classes:
        return Labels.empty(), warnings
    return (
        Labels(
            np.asarray(classes, np.int64),
            np.asarray(boxes, np.float32).reshape(-1, 4),
            np.asarray(confs, np.float32),
        ),
        warnings,
    )


def list_images(folder: str | Path) -> list[Path]:
    """Image files of a folder, sorted by name."""
    folder = Path(folder)
    return sorted(p for p in folder.iterdir() if p.suffix.lower() in IMAGE_EXTS and p.is_file())


def dataset_dirs(root: str | Path) -> tuple[Path, Path]:
    """``(images/, labels/)`` of a YOLO dataset folder, with a clear error if absent."""
    root = Path(root)
    img, lbl = root / "images", root / "labels"
    if not img.is_dir():
        raise DoorlogError(f"dataset {root} has no images/ folder")
    if not lbl.is_dir():
        raise DoorlogError(f"dataset {root} has no labels/ folder")
    return img, lbl


def split_fraction(name: str) -> float:
    """Deterministic number in [0, 1) from a file stem (SHA-1): the train/val split key."""
    return int(hashlib.sha1(name.encode("utf-8")).hexdigest()[:12], 16) / float(16**12)


def is_val(name: str, val_fraction: float) -> bool:
    """True when the image ``name`` (stem) belongs to the validation part."""
    return split_fraction(name) < val_fraction


@dataclass
class Sample:
    """One dataset image: its path and labels."""

    path: Path
    labels: Labels


@dataclass
class YoloDataset:
    """Images + labels of one or more YOLO folders, optionally one split of them."""

    samples: list[Sample] = field(default_factory=list)
    warnings: list[str] = field(default_factory=list)

    @staticmethod
    def load(
        roots: list[str | Path] | str | Path,
        num_classes: int,
        split: str = "all",
        val_fraction: float = 0.15,
    ) -> YoloDataset:
        """Read label files of ``roots``; ``split`` is ``"train"``, ``"val"`` or ``"all"``."""
        if isinstance(roots, (str, Path)):
            roots = [roots]
        ds = YoloDataset()
        for root in roots:
            img_dir, lbl_dir = dataset_dirs(root)
            for p in list_images(img_dir):
                v = is_val(p.stem, val_fraction)
                if (split == "train" and v) or (split == "val" and not v):
                    continue
                lf = lbl_dir / f"{p.stem}.txt"
                if lf.exists():
                    labels, warn = parse_label_file(lf, num_classes)
                    ds.warnings.extend(warn)
                else:
                    labels = Labels.empty()
                ds.samples.append(Sample(p, labels))
        return ds

    def __len__(self) -> int:
        return len(self.samples)


def read_image(path: str | Path) -> np.ndarray:
    """BGR uint8 image; unreadable or empty files are a :class:`DoorlogError`."""
    path = Path(path)
    try:
        data = np.fromfile(str(path), dtype=np.uint8)
    except OSError as exc:
        raise DoorlogError(f"cannot read image {path}: {exc}") from exc
    img = cv2.imdecode(data, cv2.IMREAD_COLOR) if data.size else None
    if img is None or img.size == 0:
        raise DoorlogError(f"cannot decode image {path} (empty or not an image)")
    return img


def resize_max(img: np.ndarray, size: int) -> tuple[np.ndarray, float]:
    """Resize so the longer side is ``size``; returns the image and the scale factor."""
    h, w = img.shape[:2]
    r = size / max(h, w)
    if r != 1.0:
        interp = cv2.INTER_AREA if r < 1 else cv2.INTER_LINEAR
        img = cv2.resize(img, (max(1, round(w * r)), max(1, round(h * r))), interpolation=interp)
    return img, r


def letterbox(img: np.ndarray, size: int) -> tuple[np.ndarray, float, tuple[int, int]]:
    """Resize (longer side ``size``) and pad to ``size x size`` centred; returns image, scale,
    ``(pad_x, pad_y)``."""
    im, r = resize_max(img, size)
    h, w = im.shape[:2]
    px, py = (size - w) // 2, (size - h) // 2
    out = np.full((size, size, 3), PAD_VALUE, np.uint8)
    out[py : py + h, px : px + w] = im
    return out, r, (px, py)


def rel_to_xyxy(boxes: np.ndarray, w: int, h: int) -> np.ndarray:
    """Relative cx cy w h -> pixel x1 y1 x2 y2."""
    b = np.asarray(boxes, np.float32).reshape(-1, 4)
    out = np.empty_like(b)
    out[:, 0] = (b[:, 0] - b[:, 2] / 2) * w
    out[:, 1] = (b[:, 1] - b[:, 3] / 2) * h
    out[:, 2] = (b[:, 0] + b[:, 2] / 2) * w
    out[:, 3] = (b[:, 1] + b[:, 3] / 2) * h
    return out


def xyxy_to_rel(boxes: np.ndarray, w: int, h: int) -> np.ndarray:
    """Pixel x1 y1 x2 y2 -> relative cx cy w h."""
    b = np.asarray(boxes, np.float32).reshape(-1, 4)
    return np.stack(
        (
            (b[:, 0] + b[:, 2]) / 2 / w,
            (b[:, 1] + b[:, 3]) / 2 / h,
            (b[:, 2] - b[:, 0]) / w,
            (b[:, 3] - b[:, 1]) / h,
        ),
        1,
    )


class TrainAugmenter:
    """Mosaic, random scale/translation, HSV jitter and left-right flips on cached images.

    Images are cached in memory, resized so the longer side is ``img_size`` (unreadable ones are
    skipped with a warning and listed in ``skipped``). ``sample(i)`` gives an
    ``img_size`` square BGR image and ``(K, 5)`` ``class x1 y1 x2 y2`` pixel boxes.
    """

    def __init__(self, ds: YoloDataset, img_size: int, cfg, rng: np.random.Generator) -> None:
        self.size = img_size
        self.cfg = cfg
        self.rng = rng
        self.images: list[np.ndarray] = []
        self.boxes: list[np.ndarray] = []
        self.skipped: list[str] = []
        for s in ds.samples:
            try:
                im, _ = resize_max(read_image(s.path), img_size)
            except DoorlogError as exc:
                log.warning("%s; skipped", exc)
                self.skipped.append(str(s.path))
                continue
            h, w = im.shape[:2]
            self.images.append(im)
            b = rel_to_xyxy(s.labels.boxes, w, h)
            self.boxes.append(np.concatenate((s.labels.classes[:, None].astype(np.float32), b), 1))
        self.mosaic_prob = cfg.mosaic

    def __len__(self) -> int:
        return len(self.images)

    def _mosaic(self, idx: int) -> tuple[np.ndarray, np.ndarray]:
        s = self.size
        canvas = np.full((2 * s, 2 * s, 3), PAD_VALUE, np.uint8)
        xc = int(self.rng.uniform(0.5 * s, 1.5 * s))
        yc = int(self.rng.uniform(0.5 * s, 1.5 * s))
        ids = [idx, *self.rng.integers(0, len(self.images), 3).tolist()]
        out = []
        for k, i in enumerate(ids):
            im, b = self.images[i], self.boxes[i].copy()
            h, w = im.shape[:2]
            if k == 0:
                x1a, y1a, x2a, y2a = max(xc - w, 0), max(yc - h, 0), xc, yc
                x1b, y1b = w - (x2a - x1a), h - (y2a - y1a)
            elif k == 1:
                x1a, y1a, x2a, y2a = xc, max(yc - h, 0), min(xc + w, 2 * s), yc
                x1b, y1b = 0, h - (y2a - y1a)
            elif k == 2:
                x1a, y1a, x2a, y2a = max(xc - w, 0), yc, xc, min(2 * s, yc + h)
                x1b, y1b = w - (x2a - x1a), 0
            else:
                x1a, y1a, x2a, y2a = xc, yc, min(xc + w, 2 * s), min(2 * s, yc + h)
                x1b, y1b = 0, 0
            canvas[y1a:y2a, x1a:x2a] = im[y1b : y1b + (y2a - y1a), x1b : x1b + (x2a - x1a)]
            b[:, [1, 3]] += x1a - x1b
            b[:, [2, 4]] += y1a - y1b
            out.append(b)
        return canvas, np.concatenate(out, 0)

    def _affine(self, img: np.ndarray, b: np.ndarray, border: int) -> tuple[np.ndarray, np.ndarray]:
        """Random scale about the centre + translation, output ``size x size``."""
        s = self.size
        h, w = img.shape[:2]
        lo, hi = self.cfg.scale
        sc = self.rng.uniform(lo, hi)
        t = self.cfg.translate
        tx = self.rng.uniform(0.5 - t, 0.5 + t) * s
        ty = self.rng.uniform(0.5 - t, 0.5 + t) * s
        m = np.array([[sc, 0, tx - sc * w / 2], [0, sc, ty - sc * h / 2]], np.float32)
        out = cv2.warpAffine(img, m, (s, s), flags=cv2.INTER_LINEAR, borderValue=(PAD_VALUE,) * 3)
        if len(b):
            nb = b.copy()
            nb[:, [1, 3]] = nb[:, [1, 3]] * sc + m[0, 2]
            nb[:, [2, 4]] = nb[:, [2, 4]] * sc + m[1, 2]
            area0 = (nb[:, 3] - nb[:, 1]) * (nb[:, 4] - nb[:, 2])
            nb[:, [1, 3]] = nb[:, [1, 3]].clip(0, s)
            nb[:, [2, 4]] = nb[:, [2, 4]].clip(0, s)
            bw, bh = nb[:, 3] - nb[:, 1], nb[:, 4] - nb[:, 2]
            keep = (bw > 2) & (bh > 2) & (bw * bh > 0.2 * area0)
            b = nb[keep]
        return out, b

    def _hsv(self, img: np.ndarray) -> np.ndarray:
        hg, sg, vg = self.cfg.hsv
        r = self.rng.uniform(-1, 1, 3) * (hg, sg, vg) + 1
        hue, sat, val = cv2.split(cv2.cvtColor(img, cv2.COLOR_BGR2HSV))
        x = np.arange(0, 256, dtype=np.float32)
        lut_h = ((x * r[0]) % 180).astype(np.uint8)
        lut_s = np.clip(x * r[1], 0, 255).astype(np.uint8)
        lut_v = np.clip(x * r[2], 0, 255).astype(np.uint8)
        hsv = cv2.merge((cv2.LUT(hue, lut_h), cv2.LUT(sat, lut_s), cv2.LUT(val, lut_v)))
        return cv2.cvtColor(hsv, cv2.COLOR_HSV2BGR)

    def sample(self, idx: int, mosaic: bool = True) -> tuple[np.ndarray, np.ndarray]:
        """One augmented training image (``size x size`` BGR) and its ``(K, 5)`` boxes."""
        if mosaic and self.rng.random() < self.mosaic_prob:
            img, b = self._mosaic(idx)
        else:
            img, b = self.images[idx], self.boxes[idx]
        img, b = self._affine(img, b, 0)
        img = self._hsv(img)
        if self.rng.random() < self.cfg.flip_lr:
            img = np.ascontiguousarray(img[:, ::-1])
            if len(b):
                b = b.copy()
                x1 = self.size - b[:, 3]
                b[:, 3] = self.size - b[:, 1]
                b[:, 1] = x1
        return img, b
