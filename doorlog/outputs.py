"""The JSON outputs of a processed log, as typed records: ``info.json`` (:class:`LogInfo`),
``grasp_summary.json`` (:class:`GraspSummary`), ``articulation.json``
(:class:`ArticulationResult`) and ``trajectory_summary.json`` (:class:`TrajectorySummary`).

Writers build the record and call :func:`write_output`; readers call :meth:`load` on the class,
which names the file and the field when the JSON is not what the stage writes. (The Parquet
outputs have their schemas in :mod:`doorlog.schemas`.)
"""

from __future__ import annotations

import json
import math
import os
from dataclasses import asdict, dataclass, field, fields
from pathlib import Path
from typing import Any, ClassVar, TypeVar

from doorlog.errors import DoorlogError
from doorlog.util.atomic import atomic_path

T = TypeVar("T", bound="_Output")


class OutputError(DoorlogError):
    """A JSON output is missing, unreadable or not what its stage writes."""


def _json_default(o: Any) -> Any:
    if hasattr(o, "tolist"):  # numpy arrays and scalars
        return o.tolist()
    if isinstance(o, Path):
        return str(o)
    return str(o)


def _finite_or_none(v: float | None) -> float | None:
    return float(v) if v is not None and math.isfinite(v) else None


@dataclass
class _Output:
    FILE: ClassVar[str] = ""

    @classmethod
    def from_json(cls: type[T], data: Any, where: str | None = None) -> T:
        where = where or cls.FILE
        if not isinstance(data, dict):
            raise OutputError(f"{where}: not a JSON object")
        declared = {f.name: f for f in fields(cls)}
        names = set(declared) - {
            "extra"
        }  # ``extra``: the keys no field names (if the class has it)
        known = {k: v for k, v in data.items() if k in names}
        missing = [n for n, f in declared.items() if n in names and _required(f) and n not in known]
        if missing:
            raise OutputError(f"{where}: missing field(s) {', '.join(missing)}")
        if "extra" in declared:
            known["extra"] = {k: v for k, v in data.items() if k not in names}
        try:
            obj = cls(**known)
            obj._check(where)
        except (TypeError, ValueError) as e:
            raise OutputError(f"{where}: {e}") from None
        return obj

    @classmethod
    def load(cls: type[T], folder: str | os.PathLike[str]) -> T:
        """The output ``folder/FILE``; :class:`OutputError` if missing or malformed."""
        p = Path(folder) / cls.FILE
        if not p.is_file():
            raise OutputError(f"{p}: missing")
        try:
            data = json.loads(p.read_text())
        except (OSError, ValueError) as e:
            raise OutputError(f"{p}: not readable JSON ({e})") from None
        return cls.from_json(data, str(p))

    @classmethod
    def load_or_none(cls: type[T], folder: str | os.PathLike[str]) -> T | None:
        """As :meth:`load`, but None when the stage did not write the file."""
        return cls.load(folder) if (Path(folder) / cls.FILE).is_file() else None

    def _check(self, where: str) -> None:  # noqa: B027 - optional hook
        """Raise ValueError when a field's value is out of its domain."""

    def to_json(self) -> dict[str, Any]:
        d = asdict(self)
        extra = d.pop("extra", {}) or {}
        return {**{k: v for k, v in d.items() if v is not None}, **extra}


def _required(f) -> bool:
    from dataclasses import MISSING

    return f.default is MISSING and f.default_factory is MISSING


def write_output(folder: str | os.PathLike[str], record: _Output) -> Path:
    """Write ``record`` as ``folder/FILE`` atomically and return the path."""
    path = Path(folder) / record.FILE
    with atomic_path(path) as tmp:
        tmp.write_text(json.dumps(record.to_json(), indent=1, default=_json_default))
    return path


@dataclass
class TopicInfo:
    type: str
    count: int


@dataclass
class LogInfo(_Output):
    """``info.json``: the ingest stage's log summary, and the log settings every stage used."""

    FILE: ClassVar[str] = "info.json"
    path: str
    format: str
    start_ns: int
    end_ns: int
    duration_s: float
    topics: dict[str, Any] = field(default_factory=dict)
    warnings: list[str] = field(default_factory=list)
    log_config: dict[str, Any] | None = None
    map_from_odom: list[list[float]] = field(default_factory=list)  # stamp, x y z, qx qy qz qw

    def _check(self, where: str) -> None:
        self.start_ns, self.end_ns = int(self.start_ns), int(self.end_ns)
        self.topics = {
            t: v if isinstance(v, TopicInfo) else TopicInfo(str(v["type"]), int(v["count"]))
            for t, v in self.topics.items()
        }

    def to_json(self) -> dict[str, Any]:
        d = super().to_json()
        d["topics"] = {t: asdict(v) for t, v in self.topics.items()}
        return d


FITTED = ("rigid", "prismatic", "revolute")


@dataclass
class GraspSummary(_Output):
    """``grasp_summary.json``: which boxes the grasp stage used (``boxes``: ``detections`` or
    ``truth``), what it got from them and, when no handle could be grasped, why (``status``
    ``ok``, ``no detections`` or ``no handle grasps``, with a ``reason``)."""

    FILE: ClassVar[str] = "grasp_summary.json"
    boxes: str
    status: str
    frames: int = 0  # RGB-D frames looked at
    frames_with_boxes: int = 0
    boxes_by_source: dict[str, int] = field(default_factory=dict)  # detector, proposal, truth
    handle_rows: int = 0
    ok_grasps: int = 0
    handle_tracks: int = 0
    ring_plane: int = 0  # handle rows segmented on a depth ring (no door box)
    reason: str | None = None
    robot: dict[str, str] | None = None  # the IK's robot model: source (log, file, doorlog), where

    BOXES: ClassVar[tuple[str, ...]] = ("detections", "truth")
    STATUSES: ClassVar[tuple[str, ...]] = ("ok", "no detections", "no handle grasps")

    def _check(self, where: str) -> None:
        if self.boxes not in self.BOXES:
            raise ValueError(f"unknown boxes {self.boxes!r}")
        if self.status not in self.STATUSES:
            raise ValueError(f"unknown status {self.status!r}")


@dataclass
class ArticulationResult(_Output):
    """``articulation.json``: the articulation stage's one fit of the door (``doorlog fit
    --json``'s object plus ``status`` and ``warnings``). ``model`` is ``none`` when there were
    too few observations; ``posterior``, ``bic`` and ``params`` are then empty."""

    FILE: ClassVar[str] = "articulation.json"
    status: str
    model: str
    n: int
    posterior: dict[str, float] = field(default_factory=dict)
    bic: dict[str, float | None] = field(default_factory=dict)
    params: dict[str, Any] = field(default_factory=dict)
    warnings: list[str] = field(default_factory=list)
    terms: dict[str, dict[str, Any]] = field(default_factory=dict)  # per model: score terms
    decided_by: str | None = None  # fit, prior, complexity, hand_turn (Selection) or leaf
    trimmed: list[int] = field(default_factory=lambda: [0, 0])  # dropped at start and end
    refined: dict[str, Any] = field(default_factory=dict)  # hand_orientation/front_normal, or {}

    def _check(self, where: str) -> None:
        if self.model not in (*FITTED, "none"):
            raise ValueError(f"unknown model {self.model!r}")
        if self.model in FITTED and self.model not in self.posterior:
            raise ValueError(f"no posterior of the selected model {self.model!r}")
        self.n = int(self.n)
        self.posterior = {k: float(v) for k, v in self.posterior.items()}
        self.bic = {k: _finite_or_none(v) for k, v in self.bic.items()}

    @property
    def fitted(self) -> bool:
        """A model was selected (rigid included)."""
        return self.model in FITTED

    @property
    def moves(self) -> bool:
        """The selected model is one the door moves along (prismatic or revolute)."""
        return self.model in ("prismatic", "revolute")

    def to_json(self) -> dict[str, Any]:
        d = asdict(self)
        if not self.fitted:  # as the stage writes a failed fit: no empty tables
            d = {k: v for k, v in d.items() if k in ("status", "model", "n")}
        return d


HUMAN_DEMO_ICP = "human_demo_icp"  # a trajectory in the first camera frame (a log without TF)


@dataclass
class TrajectorySummary(_Output):
    """``trajectory_summary.json``: where the handle trajectory came from (``source``:
    ``robot_fk``, ``human_demo``, ``human_demo_icp`` or ``none``) and whether there is one
    (``status``: ``ok``, or why not with a ``reason``). ``extra`` holds a human demonstration's
    cluster figures (``docs/manip.md``)."""

    FILE: ClassVar[str] = "trajectory_summary.json"
    source: str
    status: str
    n_points: int = 0
    frame: str | None = None
    reason: str | None = None
    extra: dict[str, Any] = field(default_factory=dict)

    SOURCES: ClassVar[tuple[str, ...]] = ("robot_fk", "human_demo", HUMAN_DEMO_ICP, "none")

    def _check(self, where: str) -> None:
        if self.source not in self.SOURCES:
            raise ValueError(f"unknown source {self.source!r}")
        self.n_points = int(self.n_points)

    @classmethod
    def of(cls, summary: dict[str, Any]) -> TrajectorySummary:
        """From the trajectory stage's summary dict."""
        return cls.from_json(summary, "trajectory summary")
