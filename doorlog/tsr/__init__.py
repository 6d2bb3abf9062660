"""Task Space Regions (Berenson et al.) as defined in ``../shared/METHOD.md``, and door TSRs."""

from doorlog.tsr.doors import DoorTSR, drawer_tsr, hinge_tsr
from doorlog.tsr.tsr import TSR, TSRChain, displacement, rpy_from_matrix, transform_from_xyzrpy

__all__ = [
    "TSR",
    "DoorTSR",
    "TSRChain",
    "displacement",
    "drawer_tsr",
    "hinge_tsr",
    "rpy_from_matrix",
    "transform_from_xyzrpy",
]
