"""Detection boxes for the grasp stage: from a Parquet file, the simulator's truth, or the
detector.

A detections Parquet has one row per box: ``stamp_ns`` (int64, the RGB image's header stamp),
``class`` (``door``, ``handle``, ``cabinet_door``, ``refrigerator_door``), ``score``, ``x1, y1,
x2, y2`` (pixels, x right, y down). The simulator's ``LOG.truth.parquet`` (``docs/simulator.md``)
gives boxes ``vx0 vy0 vx1 vy1`` (visible pixels) or ``x0 y0 x1 y1`` (projected), class ``cls``.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pandas as pd

from doorlog.detect.classes import CLASS_NAMES
from doorlog.errors import DoorlogError
from doorlog.schemas import DETECTIONS, read_table


@dataclass(frozen=True, slots=True)
class Detection:
    """One box of one RGB image (pixels); ``object_id`` names the true object when known;
    ``source``: ``detector``, ``truth`` (the simulator's boxes) or ``proposal`` (geometric)."""

    stamp_ns: int
    cls: str
    score: float
    x1: float
    y1: float
    x2: float
    y2: float
    object_id: str = ""
    source: str = "detector"


DetectionSource = Callable[[int, np.ndarray], list[Detection]]


def _from_frame(
    df: pd.DataFrame, where: str, source: str = "detector"
) -> dict[int, list[Detection]]:
    bad = sorted(set(df["class"]) - set(CLASS_NAMES))
    if bad:
        raise DoorlogError(f"{where}: unknown class(es) {', '.join(map(str, bad))}")
    out: dict[int, list[Detection]] = {}
    oid = df["object_id"].astype(str) if "object_id" in df else pd.Series([""] * len(df))
    cols = zip(
        df["stamp_ns"].astype("int64"),
        df["class"].astype(str),
        df["score"].astype(float),
        df["x1"].astype(float),
        df["y1"].astype(float),
        df["x2"].astype(float),
        df["y2"].astype(float),
        oid,
        strict=True,
    )
    for s, c, sc, a, b, x, y, o in cols:
        out.setdefault(int(s), []).append(Detection(int(s), c, sc, a, b, x, y, o, source))
    return out


def load_detections(path: str | Path) -> dict[int, list[Detection]]:
    """Boxes of a detections Parquet, keyed by RGB stamp."""
    p = Path(path)
    if not p.is_file():
        raise DoorlogError(f"{p}: detections file not found")
    return _from_frame(read_table(p, DETECTIONS, extra=True), str(p))


def truth_path(log_path: str | Path) -> Path:
    """``X.truth.parquet`` beside log ``X.mcap`` (the simulator's box truth)."""
    p = Path(log_path)
    stem = p.name[: -len(p.suffix)] if p.suffix else p.name
    return p.with_name(stem + ".truth.parquet")


def load_truth_boxes(
    path: str | Path, visible: bool = True, min_visible_px: int = 1
) -> dict[int, list[Detection]]:
    """Boxes of a simulator truth Parquet as detections (score 1): visible-pixel boxes by default,
    objects with fewer than ``min_visible_px`` visible pixels left out."""
    p = Path(path)
    if not p.is_file():
        raise DoorlogError(f"{p}: truth file not found")
    from doorlog.sim.truth import read_truth_boxes

    df = read_truth_boxes(p)
    df = df[df["visible_px"] >= min_visible_px]
    k = ("vx0", "vy0", "vx1", "vy1") if visible else ("x0", "y0", "x1", "y1")
    out = pd.DataFrame(
        {
            "stamp_ns": df["stamp_ns"],
            "class": df["cls"],
            "score": 1.0,
            "x1": df[k[0]],
            "y1": df[k[1]],
            "x2": df[k[2]],
            "y2": df[k[3]],
            "object_id": df["object_id"],
        }
    )
    return _from_frame(out, str(p), "truth")


def table_source(
    boxes: dict[int, list[Detection]], tolerance_ns: int = 1_000_000
) -> DetectionSource:
    """Look up the boxes of an image by its stamp (nearest within ``tolerance_ns``)."""
    stamps = sorted(boxes)

    def get(stamp_ns: int, rgb: np.ndarray) -> list[Detection]:
        return nearest_boxes(boxes, stamps, stamp_ns, tolerance_ns)

    return get


def nearest_boxes(
    boxes: dict[int, list[Detection]], stamps: list[int], stamp_ns: int, tolerance_ns: int
) -> list[Detection]:
    """The boxes of the image stamped ``stamp_ns``: its own, else those of the nearest stamp in
    ``stamps`` (the sorted keys of ``boxes``) within ``tolerance_ns``, restamped; else none."""
    import bisect

    if stamp_ns in boxes:
        return boxes[stamp_ns]
    if not stamps:
        return []
    i = bisect.bisect_left(stamps, stamp_ns)
    cand = [j for j in (i - 1, i) if 0 <= j < len(stamps)]
    j = min(cand, key=lambda j: abs(stamps[j] - stamp_ns))
    if abs(stamps[j] - stamp_ns) <= tolerance_ns:
        return [Detection(stamp_ns, *_fields(d)) for d in boxes[stamps[j]]]
    return []


class LiveDetections:
    """The detector's boxes while the detect stage makes them, for a grasp stage running beside
    it (:mod:`doorlog.pipeline.engine`).

    The detect stage :meth:`publish`-es each batch's rows and :meth:`close`-s the stream; the grasp
    stage's :meth:`source` answers a frame as :func:`table_source` over the finished table would,
    waiting until boxes beyond that frame's stamp window have come (or the stream is closed).
    Every answer is recorded, and :meth:`agrees` checks them all against the finished table, so a
    log whose image stamps run out of order is found out (the engine then redoes the grasp stage
    from the file)."""

    def __init__(self, tolerance_ns: int = 1_000_000) -> None:
        import threading

        self.tolerance_ns = tolerance_ns
        self._cond = threading.Condition()
        self._boxes: dict[int, list[Detection]] = {}
        self._stamps: list[int] = []  # sorted
        self._latest: int | None = None  # the highest stamp published
        self._closed = False
        self.ok = True
        self.answers: list[tuple[int, list[Detection]]] = []

    def publish(self, stamps: list[int], rows: list[tuple]) -> None:
        """One batch: the stamps of its images and its rows (``DETECTIONS`` columns)."""
        import bisect

        df = DETECTIONS.conform(pd.DataFrame(rows, columns=DETECTIONS.names))
        got = _from_frame(df, "detect")
        with self._cond:
            for s, dets in got.items():
                if s not in self._boxes:
                    bisect.insort(self._stamps, s)
                self._boxes.setdefault(s, []).extend(dets)
            for s in stamps:
                self._latest = s if self._latest is None else max(self._latest, int(s))
            self._cond.notify_all()

    def close(self, ok: bool = True) -> None:
        """No more boxes: the detect stage finished (``ok``) or failed."""
        with self._cond:
            if not self._closed:
                self._closed, self.ok = True, ok
            self._cond.notify_all()

    def _ready(self, stamp_ns: int) -> bool:
        return self._closed or (
            self._latest is not None and self._latest > stamp_ns + self.tolerance_ns
        )

    def source(self) -> DetectionSource:
        def get(stamp_ns: int, rgb: np.ndarray) -> list[Detection]:
            with self._cond:
                self._cond.wait_for(lambda: self._ready(int(stamp_ns)))
                if not self.ok:
                    raise DoorlogError("the detect stage failed: no boxes")
                got = nearest_boxes(self._boxes, self._stamps, int(stamp_ns), self.tolerance_ns)
                found = list(got)  # a copy: a later batch may still extend the frame's list
                self.answers.append((int(stamp_ns), found))
                return found

        return get

    def agrees(self, boxes: dict[int, list[Detection]]) -> bool:
        """Whether every answer given is what :func:`table_source` over ``boxes`` gives."""
        src = table_source(boxes, self.tolerance_ns)
        return all(src(s, np.empty(0)) == got for s, got in self.answers)


def _fields(d: Detection) -> tuple:
    return (d.cls, d.score, d.x1, d.y1, d.x2, d.y2, d.object_id, d.source)


def detector_source(weights: str | Path | None, min_score: float = 0.25) -> DetectionSource:
    """Run ``doorlog.detect``'s predictor on each RGB image (boxes with score >= ``min_score``)."""
    try:
        from doorlog.detect.infer import Predictor
    except ImportError as exc:
        raise DoorlogError(f"the detector is not available ({exc})") from None
    pred = Predictor.from_weights(weights)
    names = list(pred.class_names)

    def get(stamp_ns: int, rgb: np.ndarray) -> list[Detection]:
        (det,) = pred([np.ascontiguousarray(rgb[..., ::-1])])  # the predictor takes BGR
        out = []
        for b, s, c in zip(det.boxes, det.scores, det.classes, strict=True):
            name = names[int(c)] if int(c) < len(names) else str(c)
            if s >= min_score and name in CLASS_NAMES:
                out.append(Detection(stamp_ns, name, float(s), *map(float, b)))
        return out

    return get
