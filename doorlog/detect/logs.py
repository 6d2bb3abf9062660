"""Detection on the RGB frames of a log: ``detections.parquet`` (``stamp_ns, class, score,
x1, y1, x2, y2``, pixels, canonical class names).

The one detect-on-a-log path: the pipeline's ``detect`` stage and ``doorlog detect LOG`` both call
:func:`detect_log`, so both write the same table, :data:`doorlog.schemas.DETECTIONS`."""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path

import numpy as np
import pandas as pd

from doorlog.config import TopicConfig
from doorlog.errors import DoorlogError
from doorlog.schemas import DETECTIONS, write_table


def _bgr(img) -> np.ndarray:
    from doorlog.io.frames import rgb_of

    return np.ascontiguousarray(rgb_of(img)[..., ::-1])


def detect_log(
    log: str | Path,
    out: str | Path,
    weights: str | Path | None = None,
    stride: int = 1,
    conf: float = 0.25,
    batch: int = 8,
    detector: Callable[[list[np.ndarray]], list] | None = None,
    class_names: list[str] | None = None,
    topics: TopicConfig | None = None,
    warn: Callable[[str], None] | None = None,
    live=None,
) -> pd.DataFrame:
    """Run the detector (default: the shipped model) on every ``stride``-th RGB image of ``log``;
    write the boxes with score >= ``conf`` to ``out`` (a parquet file) and return them.

    ``detector`` (called on lists of BGR images, returning objects with ``boxes``, ``scores`` and
    ``classes``) and ``class_names`` replace the model built from ``weights``/``conf``; ``batch``
    is the number of images per call. The RGB topic is the first of ``topics.rgb`` in the log.
    Class names are made canonical; boxes of classes doorlog does not know are dropped (``warn``
    says so), and a model with none of its classes is a :class:`DoorlogError`. ``live``
    (:class:`~doorlog.geometry.detections.LiveDetections`) receives each batch's boxes as they
    come, for a grasp stage running beside this one.
    """
    from doorlog.detect.classes import CLASS_NAMES, canonical_name, check_model_classes
    from doorlog.errors import DecodeError
    from doorlog.io import open_log, pick_topic
    from doorlog.io.frames import rgb_of
    from doorlog.io.prefetch import prefetch

    if stride < 1:
        raise DoorlogError("detect stride must be >= 1")
    if batch < 1:
        raise DoorlogError("detect batch must be >= 1")
    if detector is None:
        from doorlog.detect.export import predictor_for

        # onnxruntime when installed (several times faster on a CPU), else torch
        pred = predictor_for(weights, "auto", conf=conf)
        detector, class_names = pred, list(pred.class_names)
    names = [canonical_name(n) for n in class_names or []]
    if class_names is not None:
        for w in check_model_classes(list(class_names), f"detector {weights or '(default)'}"):
            if warn:
                warn(w)
    rows: list[tuple] = []
    # a Predictor takes the log's RGB as it is (no BGR copy of every frame); others get BGR
    on_rgb = getattr(detector, "predict_rgb", None)
    run = on_rgb or detector

    def flush(stamps: list[int], imgs: list[np.ndarray]) -> None:
        start = len(rows)
        for t, d in zip(stamps, run(imgs), strict=True):
            for (x1, y1, x2, y2), s, c in zip(d.boxes, d.scores, d.classes, strict=True):
                if s >= conf and int(c) < len(names) and names[int(c)] in CLASS_NAMES:
                    rows.append(
                        (
                            int(t),
                            names[int(c)],
                            float(s),
                            float(x1),
                            float(y1),
                            float(x2),
                            float(y2),
                        )
                    )
        if live is not None:
            live.publish(stamps, rows[start:])

    with open_log(log) as reader:
        topic = pick_topic(reader, (topics or TopicConfig()).rgb, "RGB image")
        stamps: list[int] = []
        imgs: list[np.ndarray] = []

        def frames():  # decoded in a thread while the model runs
            for i, msg in enumerate(reader.messages([topic])):
                if i % stride:
                    continue
                try:
                    img = rgb_of(msg.data) if on_rgb else _bgr(msg.data)
                except DecodeError as exc:
                    raise DecodeError(f"{log}: {topic}: {exc}") from exc
                yield msg.data.header.stamp_ns, img

        for stamp, img in prefetch(frames(), depth=2 * batch):
            stamps.append(stamp)
            imgs.append(img)
            if len(imgs) >= batch:
                flush(stamps, imgs)
                stamps, imgs = [], []
        if imgs:
            flush(stamps, imgs)
    df = DETECTIONS.conform(pd.DataFrame(rows, columns=DETECTIONS.names))
    write_table(df, out, DETECTIONS)
    return df
