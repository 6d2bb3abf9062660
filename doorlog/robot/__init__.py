"""The HSR robot model: the project's kinematic table, URDF generation and Pinocchio FK."""

from doorlog.robot.hsr import (
    CAMERA_FRAME,
    JOINTS,
    PALM_FRAME,
    STATE_JOINTS,
    BasePose,
    HSRModel,
    load_model,
    urdf_string,
)

__all__ = [
    "CAMERA_FRAME",
    "JOINTS",
    "PALM_FRAME",
    "STATE_JOINTS",
    "BasePose",
    "HSRModel",
    "load_model",
    "urdf_string",
]
