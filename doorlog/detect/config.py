"""Detector defaults. The dataclass defaults equal ``configs/detector.yaml`` (checked by a test)."""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from doorlog.detect.classes import CLASS_NAMES
from doorlog.errors import ConfigError


@dataclass
class ModelConfig:
    """Network shape: channel widths of the five backbone stages and blocks per stage."""

    widths: list[int] = field(default_factory=lambda: [16, 24, 48, 96, 192])
    depths: list[int] = field(default_factory=lambda: [1, 1, 1, 1])
    head_width: int = 64
    strides: list[int] = field(default_factory=lambda: [8, 16, 32])


@dataclass
class TrainConfig:
    """Optimisation, augmentation and assignment settings of ``doorlog train``."""

    epochs: int = 60
    img_size: int = 320
    batch_size: int = 16
    val_fraction: float = 0.15
    lr: float = 0.002
    lr_final_ratio: float = 0.05
    weight_decay: float = 0.01
    warmup_epochs: float = 2.0
    ema_decay: float = 0.9998
    ema_tau: float = 1000.0
    mosaic: float = 1.0
    close_mosaic: int = 5
    scale: list[float] = field(default_factory=lambda: [0.5, 1.5])
    translate: float = 0.1
    flip_lr: float = 0.5
    hsv: list[float] = field(default_factory=lambda: [0.015, 0.7, 0.4])
    topk: int = 10
    center_radius: float = 2.5
    align_alpha: float = 0.5
    align_beta: float = 6.0
    target_iou_floor: float = 0.5
    box_gain: float = 7.5
    cls_gain: float = 0.5
    seed: int = 0
    threads: int = 1


@dataclass
class InferConfig:
    """Post-processing defaults of ``doorlog detect`` and of validation during training."""

    img_size: int = 320
    conf: float = 0.001
    iou_nms: float = 0.6
    max_det: int = 300


@dataclass
class DetectorConfig:
    """All detector settings."""

    class_names: list[str] = field(default_factory=lambda: list(CLASS_NAMES))
    model: ModelConfig = field(default_factory=ModelConfig)
    train: TrainConfig = field(default_factory=TrainConfig)
    infer: InferConfig = field(default_factory=InferConfig)

    def to_dict(self) -> dict[str, Any]:
        """Plain dict (only lists, numbers and strings): safe in a weights-only checkpoint."""
        return dataclasses.asdict(self)

    @classmethod
    def from_dict(cls, d: dict[str, Any]) -> DetectorConfig:
        """Inverse of :meth:`to_dict`; unknown keys are a :class:`ConfigError`."""
        try:
            return cls(
                class_names=list(d.get("class_names", CLASS_NAMES)),
                model=ModelConfig(**d.get("model", {})),
                train=TrainConfig(**d.get("train", {})),
                infer=InferConfig(**d.get("infer", {})),
            )
        except TypeError as exc:
            raise ConfigError(f"invalid detector config: {exc}") from exc


def load_config(path: str | Path | None = None) -> DetectorConfig:
    """Read a detector YAML (the layout of ``configs/detector.yaml``); ``None`` gives the defaults."""
    if path is None:
        return DetectorConfig()
    from doorlog.config import load_yaml

    return DetectorConfig.from_dict(load_yaml(path))
