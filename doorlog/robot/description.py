"""Which robot model a log is analysed with: the log's own URDF, a user's, or doorlog's.

A real HSR (and the simulator) publishes its URDF on ``/robot_description``; FK and IK use it
by default, so a log is analysed with the robot that recorded it. ``--urdf`` overrides it, and
doorlog's own HSR model (:func:`doorlog.robot.hsr.urdf_string`) is the fallback for a log
without one, or with one that lacks what the stages need (then with a warning).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING

from doorlog.errors import DoorlogError

if TYPE_CHECKING:
    from doorlog.io.base import LogReader
    from doorlog.robot.hsr import HSRModel

#: what FK and whole-body IK need of a robot model
REQUIRED_JOINTS = ("arm_lift_joint", "arm_flex_joint", "arm_roll_joint", "wrist_flex_joint",
                   "wrist_roll_joint")  # fmt: skip
REQUIRED_FRAMES = ("base_footprint", "hand_palm_link")


@dataclass(frozen=True)
class RobotDescription:
    """A URDF and where it came from (``source``: ``log``, ``file`` or ``doorlog``)."""

    xml: str
    source: str
    where: str  # the topic, the file, or doorlog's module
    _model: HSRModel | None = field(default=None, init=False, repr=False, compare=False)

    def model(self) -> HSRModel:
        """The Pinocchio model, built once (:func:`check` and the stages share it)."""
        if self._model is None:
            from doorlog.robot.hsr import HSRModel

            object.__setattr__(self, "_model", HSRModel(xml=self.xml))
        return self._model

    def to_json(self) -> dict[str, str]:
        return {"source": self.source, "where": self.where}


def builtin() -> RobotDescription:
    """doorlog's own HSR model."""
    from doorlog.robot.hsr import urdf_string

    return RobotDescription(urdf_string(), "doorlog", "doorlog.robot.hsr")


def from_file(path: str | Path) -> RobotDescription:
    """A user's URDF file (a :class:`DoorlogError` if unreadable or unusable)."""
    p = Path(path)
    try:
        xml = p.read_text()
    except OSError as exc:
        raise DoorlogError(f"{p}: cannot read the URDF ({exc.strerror})") from None
    desc = RobotDescription(xml, "file", str(p))
    problem = check(desc)
    if problem:
        raise DoorlogError(f"{p}: {problem}")
    return desc


def check(desc: RobotDescription) -> str | None:
    """Why ``desc`` cannot drive FK and IK, or None when it can."""
    try:
        model = desc.model().model
    except Exception as exc:  # noqa: BLE001 - Pinocchio raises several types for a bad URDF
        return f"not a usable URDF ({type(exc).__name__}: {str(exc).splitlines()[0][:120]})"
    missing = [j for j in REQUIRED_JOINTS if not model.existJointName(j)]
    missing += [f for f in REQUIRED_FRAMES if not model.existFrame(f)]
    return f"the robot model lacks {', '.join(missing)}" if missing else None


def from_log(reader: LogReader, topic: str) -> RobotDescription | None:
    """The last URDF the log published on ``topic``, or None when it has none."""
    if topic not in reader.topic_types():
        return None
    xml = None
    for m in reader.messages([topic], strict=False):
        text = getattr(m.data, "data", None)
        if isinstance(text, str) and text.strip():
            xml = text
    return RobotDescription(xml, "log", topic) if xml is not None else None


def resolve(
    reader: LogReader | None,
    topic: str,
    urdf: str | Path | None = None,
    warn: Callable[[str], None] | None = None,
) -> RobotDescription:
    """``--urdf`` when given, else the log's URDF when usable, else doorlog's model."""
    if urdf is not None:
        return from_file(urdf)
    desc = from_log(reader, topic) if reader is not None else None
    if desc is None:
        return builtin()
    problem = check(desc)
    if problem:
        if warn is not None:
            warn(f"the log's {topic} is not used ({problem}); doorlog's HSR model instead")
        return builtin()
    return desc
