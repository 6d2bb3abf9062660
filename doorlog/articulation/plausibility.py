"""Physical plausibility of articulation parameters: explicit priors on the model parameters.

With the trajectory frame's up direction ``g`` known (``ArticulationConfig.gravity``; odom and
REP 103 frames: +z), doors hinge about a vertical axis (a dishwasher or an oven door about a
horizontal one, with weight ``horizontal_hinge_weight``) and drawers slide horizontally (a sash
window vertically, weight ``vertical_slide_weight``); the angle to the nearest allowed direction
is Gaussian with standard deviation ``direction_prior_deg``. A hinge radius (the handle's
distance to the hinge) lies in ``radius_range`` (door sizes): never below it (a small circle
through a still handle's noise is no hinge), above it with a Gaussian tail of width
``radius_prior_width``.

Every term is a log density *relative to its most plausible value* (0 there, negative away from
it, ``-inf`` beyond ``TRUNCATE`` widths: with the defaults a hinge tilted more than 15 deg from
both vertical and horizontal, or of more than 1.35 m radius, is not a door), so the terms of
different models compare directly: the selection score of a model is
``-2 (log L + log prior) + k log N``. ``gravity: null`` turns the direction terms off (a frame
whose up direction is unknown); ``priors: false`` turns every term off (the thesis's BIC alone).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from doorlog.articulation.config import ArticulationConfig

TRUNCATE = 3.0  # a prior is zero beyond this many widths from every plausible value


def _mixture(dev_rad: np.ndarray, width: float, alt_weight: float) -> np.ndarray:
    """log of ``(1-w) N(dev) + w N(pi/2 - dev)`` relative to its maximum (``dev`` in [0, pi/2]),
    truncated: ``-inf`` farther than ``TRUNCATE`` widths from both peaks."""
    a = (1.0 - alt_weight) * np.exp(-0.5 * (dev_rad / width) ** 2)
    b = alt_weight * np.exp(-0.5 * ((0.5 * math.pi - dev_rad) / width) ** 2)
    peak = max(1.0 - alt_weight, alt_weight)
    out = np.log(np.maximum(a + b, 1e-300) / peak)
    far = (dev_rad > TRUNCATE * width) & (0.5 * math.pi - dev_rad > TRUNCATE * width)
    if alt_weight == 0:
        far = dev_rad > TRUNCATE * width
    return np.where(far, -np.inf, out)


def max_radius(cfg: ArticulationConfig) -> float:
    """The largest hinge radius considered: ``max_radius``, and with priors the end of the
    radius prior's truncated tail."""
    if not cfg.priors:
        return cfg.max_radius
    return min(cfg.max_radius, cfg.radius_range[1] + TRUNCATE * cfg.radius_prior_width)


@dataclass(frozen=True)
class DirectionPrior:
    """The direction prior of one model, for the weighted least-squares refinements.

    ``target`` is the direction the refinement pulls the axis towards (``vertical``: the axis
    along ``g``; ``horizontal``: the axis normal to ``g``), chosen as the nearest peak of the
    mixture; ``scale`` (metres) weights the angular deviation against the position residuals
    (``sigma / width``, times the square root of the share of observations refined on)."""

    g: np.ndarray
    target: str
    scale: float


def up_vector(cfg: ArticulationConfig) -> np.ndarray | None:
    """The unit up direction of the trajectory frame, or None (no direction priors)."""
    if not cfg.priors or cfg.gravity is None:
        return None
    g = np.asarray(cfg.gravity, float)
    return g / np.linalg.norm(g)


def log_prior_rows(name: str, rows: np.ndarray, cfg: ArticulationConfig) -> np.ndarray:
    """(H,) log prior of parameter rows (``[c, n, r]`` revolute, ``[a, e]`` prismatic)."""
    rows = np.atleast_2d(np.asarray(rows, float))
    out = np.zeros(len(rows))
    if not cfg.priors or name == "rigid":
        return out
    g = up_vector(cfg)
    width = math.radians(cfg.direction_prior_deg)
    d = rows[:, 3:6] / np.maximum(np.linalg.norm(rows[:, 3:6], axis=1, keepdims=True), 1e-12)
    if name == "revolute":
        if g is not None:  # angle of the axis to the vertical
            out += _mixture(
                np.arccos(np.clip(np.abs(d @ g), 0, 1)), width, cfg.horizontal_hinge_weight
            )
        lo, hi = cfg.radius_range
        r = rows[:, 6]
        over = np.maximum(r - hi, 0.0)
        out += -0.5 * (over / cfg.radius_prior_width) ** 2
        out[over > TRUNCATE * cfg.radius_prior_width * (1 + 1e-9)] = -np.inf
        out[r < lo] = -np.inf  # no handle that close to its hinge (a circle through noise)
    elif name == "prismatic" and g is not None:  # angle of the direction to the horizontal
        out += _mixture(np.arcsin(np.clip(np.abs(d @ g), 0, 1)), width, cfg.vertical_slide_weight)
    return out


def log_prior(name: str, row: np.ndarray, cfg: ArticulationConfig) -> float:
    """The log prior of one parameter row."""
    return float(log_prior_rows(name, row, cfg)[0])


def direction_prior(
    name: str, row: np.ndarray, cfg: ArticulationConfig, sigma: float, share: float = 1.0
) -> DirectionPrior | None:
    """The refinement's direction prior for ``row`` (None without gravity or for rigid)."""
    g = up_vector(cfg)
    if g is None or name not in ("revolute", "prismatic"):
        return None
    d = np.asarray(row[3:6], float)
    along = abs(float(d @ g)) / max(float(np.linalg.norm(d)), 1e-12)  # cos of angle to g
    target = "vertical" if along > math.cos(math.pi / 4) else "horizontal"  # the nearest peak
    scale = sigma / math.radians(cfg.direction_prior_deg) * math.sqrt(max(share, 1e-9))
    return DirectionPrior(g, target, scale)
