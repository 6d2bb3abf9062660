"""Inference: checkpoint loading, pre-processing (letterbox), decoding and NMS."""

from __future__ import annotations

from dataclasses import dataclass
from importlib import resources
from pathlib import Path
from typing import TYPE_CHECKING, Any

import cv2
import numpy as np

from doorlog.detect.anchors import anchor_grid
from doorlog.detect.config import DetectorConfig, ModelConfig
from doorlog.detect.data import letterbox
from doorlog.errors import DoorlogError

if TYPE_CHECKING:  # torch is imported where a model runs: ONNX inference does without it
    import torch

    from doorlog.detect.model import Detector

CHECKPOINT_FORMAT = "doorlog-detector"


@dataclass
class Detections:
    """Detections of one image, in its pixel coordinates: ``boxes (K, 4)`` xyxy, ``scores (K,)``,
    ``classes (K,)`` int ids into ``class_names``."""

    boxes: np.ndarray
    scores: np.ndarray
    classes: np.ndarray

    def __len__(self) -> int:
        return len(self.scores)


def default_weights() -> Path:
    """Path of the default model shipped in the package (``doorlog/models/default.pt``)."""
    return Path(str(resources.files("doorlog") / "models" / "default.pt"))


def load_checkpoint(path: str | Path) -> dict[str, Any]:
    """Load a detector checkpoint with ``weights_only=True``; clear errors for bad files."""
    path = Path(path)
    if not path.is_file():
        raise DoorlogError(f"weights file {path} does not exist")
    import torch

    try:
        ckpt = torch.load(path, map_location="cpu", weights_only=True)
    except Exception as exc:  # noqa: BLE001 - any unpickling failure is a bad file
        raise DoorlogError(f"cannot load weights {path}: {type(exc).__name__}: {exc}") from exc
    if not isinstance(ckpt, dict) or ckpt.get("format") != CHECKPOINT_FORMAT:
        raise DoorlogError(f"{path} is not a doorlog detector checkpoint")
    return ckpt


def float_state(sd: dict[str, torch.Tensor]) -> dict[str, torch.Tensor]:
    """A stored (fp16) state dict as float32 tensors; integer buffers unchanged."""
    return {k: v.float() if v.is_floating_point() else v for k, v in sd.items()}


def model_from_checkpoint(
    ckpt: dict[str, Any], key: str = "model"
) -> tuple[Detector, DetectorConfig]:
    """Build the network of a checkpoint and load its weights (``key``: ``model`` or ``ema``)."""
    from doorlog.detect.model import Detector

    cfg = DetectorConfig.from_dict(ckpt["config"])
    model = Detector(len(cfg.class_names), ModelConfig(**ckpt["config"]["model"]))
    sd = ckpt.get(key) or ckpt["model"]
    try:
        model.load_state_dict(float_state(sd))
    except RuntimeError as exc:
        raise DoorlogError(f"checkpoint weights do not match its model config: {exc}") from exc
    model.eval()
    return model, cfg


# uint8 -> [0, 1]: x / 255.0 rounded to float32, looked up instead of divided per pixel
_UNIT = (np.arange(256) / 255.0).astype(np.float32)


def preprocess(
    images: list[np.ndarray], size: int, rgb: bool = False
) -> tuple[np.ndarray, list[tuple[float, int, int]]]:
    """BGR (``rgb``: RGB) images -> ``(N, 3, size, size)`` float32 RGB in [0, 1] and per image
    (scale, pad x, pad y)."""
    batch = np.empty((len(images), 3, size, size), np.float32)
    meta = []
    for i, im in enumerate(images):
        lb, r, (px, py) = letterbox(im, size)  # channel by channel: the order does not matter
        np.take(_UNIT, (lb if rgb else lb[:, :, ::-1]).transpose(2, 0, 1), out=batch[i])
        meta.append((r, px, py))
    return batch, meta


def _candidates(
    raw_i: np.ndarray, points: np.ndarray, conf: float, pre_nms: int
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(boxes xyxy in input pixels, scores, classes) of every pair above ``conf``, best
    ``pre_nms``."""
    dist, logits = raw_i[:, :4], raw_i[:, 4:]
    scores = 1.0 / (1.0 + np.exp(-logits.astype(np.float32)))
    a_idx, c_idx = np.nonzero(scores > conf)
    s = scores[a_idx, c_idx]
    if len(s) > pre_nms:
        top = np.argpartition(-s, pre_nms)[:pre_nms]
        a_idx, c_idx, s = a_idx[top], c_idx[top], s[top]
    boxes = np.concatenate((points[a_idx] - dist[a_idx, :2], points[a_idx] + dist[a_idx, 2:]), 1)
    return boxes, s, c_idx


def postprocess(
    raw: np.ndarray,
    size: int,
    strides: list[int],
    meta: list[tuple[float, int, int]],
    shapes: list[tuple[int, int]],
    conf: float = 0.001,
    iou: float = 0.6,
    max_det: int = 300,
    pre_nms: int = 1000,
    raw_flipped: np.ndarray | None = None,
) -> list[Detections]:
    """Network output ``(N, A, 4 + C)`` (ltrb pixel distances, class logits) -> detections.

    Every (box, class) pair scoring above ``conf`` is a candidate (multi-label), the best
    ``pre_nms`` go to class-wise NMS at ``iou``, at most ``max_det`` are kept per image.
    ``raw_flipped`` (the output for the left-right flipped input) adds its candidates, flipped
    back (test-time augmentation).
    """
    points = anchor_grid(size, size, strides)[0]
    out = []
    for i in range(raw.shape[0]):
        boxes, s, c_idx = _candidates(raw[i], points, conf, pre_nms)
        if raw_flipped is not None:
            fb, fs, fc = _candidates(raw_flipped[i], points, conf, pre_nms)
            fb = np.stack((size - fb[:, 2], fb[:, 1], size - fb[:, 0], fb[:, 3]), 1)
            boxes, s, c_idx = (
                np.concatenate((boxes, fb)),
                np.concatenate((s, fs)),
                np.concatenate((c_idx, fc)),
            )
        keep = nms(boxes, s, c_idx, iou, max_det)
        boxes, s, c = boxes[keep], s[keep], c_idx[keep]
        r, px, py = meta[i]
        h, w = shapes[i]
        boxes = (boxes - np.array([px, py, px, py], np.float32)) / r
        boxes[:, [0, 2]] = boxes[:, [0, 2]].clip(0, w)
        boxes[:, [1, 3]] = boxes[:, [1, 3]].clip(0, h)
        # a box wholly in the letterbox padding has no area left in the image: not a detection
        inside = (boxes[:, 2] > boxes[:, 0]) & (boxes[:, 3] > boxes[:, 1])
        boxes, s, c = boxes[inside], s[inside], c[inside]
        out.append(Detections(boxes.astype(np.float32), s.astype(np.float32), c.astype(np.int64)))
    return out


def nms(
    boxes: np.ndarray, scores: np.ndarray, classes: np.ndarray, iou: float, max_det: int
) -> np.ndarray:
    """Class-wise greedy NMS (OpenCV); indices of kept boxes, highest score first."""
    if len(scores) == 0:
        return np.zeros(0, np.int64)
    xywh = np.concatenate((boxes[:, :2], boxes[:, 2:] - boxes[:, :2]), 1).astype(np.float64)
    keep = cv2.dnn.NMSBoxesBatched(
        xywh.tolist(),
        scores.astype(np.float64).tolist(),
        classes.astype(np.int32).tolist(),
        0.0,
        iou,
    )
    keep = np.asarray(keep, np.int64).reshape(-1)
    keep = keep[np.argsort(-scores[keep], kind="stable")]
    return keep[:max_det]


class Predictor:
    """Runs a detector on BGR images (any size) and returns :class:`Detections` per image."""

    def __init__(
        self,
        model: Detector,
        class_names: list[str],
        img_size: int = 320,
        conf: float = 0.001,
        iou: float = 0.6,
        max_det: int = 300,
        backend: Any = None,
        tta: bool = False,
    ) -> None:
        self.model = model
        self.class_names = list(class_names)
        self.img_size = img_size
        self.conf, self.iou, self.max_det = conf, iou, max_det
        self.strides = list(model.strides) if model is not None else [8, 16, 32]
        self.backend = backend
        self.tta = tta

    @staticmethod
    def from_weights(
        path: str | Path | None = None,
        img_size: int | None = None,
        conf: float | None = None,
        iou: float | None = None,
        max_det: int | None = None,
    ) -> Predictor:
        """Load a checkpoint (default: the shipped model); ``None`` arguments use its config."""
        ckpt = load_checkpoint(path if path is not None else default_weights())
        model, cfg = model_from_checkpoint(ckpt, "model")
        inf = cfg.infer
        return Predictor(
            model,
            cfg.class_names,
            img_size or inf.img_size,
            inf.conf if conf is None else conf,
            inf.iou_nms if iou is None else iou,
            inf.max_det if max_det is None else max_det,
        )

    def raw(self, batch: np.ndarray) -> np.ndarray:
        """Network output for a preprocessed batch."""
        if self.backend is not None:
            return self.backend(batch)
        import torch

        with torch.inference_mode():
            return self.model(torch.from_numpy(batch)).numpy()

    def __call__(self, images: list[np.ndarray]) -> list[Detections]:
        """Detections on BGR images (OpenCV's order)."""
        return self._detect(images, rgb=False)

    def predict_rgb(self, images: list[np.ndarray]) -> list[Detections]:
        """Detections on RGB images (a log's order): the same as on their BGR copies."""
        return self._detect(images, rgb=True)

    def _detect(self, images: list[np.ndarray], rgb: bool) -> list[Detections]:
        if not images:
            return []
        batch, meta = preprocess(images, self.img_size, rgb)
        raw = self.raw(batch)
        flipped = self.raw(np.ascontiguousarray(batch[..., ::-1])) if self.tta else None
        shapes = [im.shape[:2] for im in images]
        return postprocess(
            raw,
            self.img_size,
            self.strides,
            meta,
            shapes,
            self.conf,
            self.iou,
            self.max_det,
            raw_flipped=flipped,
        )
