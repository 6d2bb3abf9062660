"""Articulation learning: rigid/prismatic/revolute models of handle trajectories.

MLESAC fitting (``mlesac``), BIC model selection and incremental use (``select``), priors from
experience by the thesis's Algorithm 6.2 (``prior``), the semantic map of doors
(``semantic_map``), trajectory files (``trajectory_io``), synthetic truth (``simulate``),
evaluation (``evaluation``) and plots (``plots``).
"""

from doorlog.articulation.config import ArticulationConfig, load_config
from doorlog.articulation.models import PrismaticModel, RevoluteModel, RigidModel
from doorlog.articulation.select import Selection, bic, fit_all, incremental, posteriors

__all__ = [
    "ArticulationConfig",
    "PrismaticModel",
    "RevoluteModel",
    "RigidModel",
    "Selection",
    "bic",
    "fit_all",
    "incremental",
    "load_config",
    "posteriors",
]
