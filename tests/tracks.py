"""Generated handle tracks with the simulator's slowly varying grasp drift (shared by tests)."""

from __future__ import annotations

import numpy as np

from doorlog.sim.session import smooth_noise


def slide(seed: int, n: int = 50) -> tuple[np.ndarray, np.ndarray, np.random.Generator]:
    """A horizontal slide of 0.22-0.3 m with a 3 mm drift of 4 samples' width: the positions,
    the true direction, and the generator for further draws."""
    rng = np.random.default_rng(seed)
    yaw = rng.uniform(-np.pi, np.pi)
    e = np.array([np.cos(yaw), np.sin(yaw), 0.0])
    s = np.linspace(0.0, rng.uniform(0.22, 0.3), n)
    pts = rng.uniform(-1, 1, 3) + np.outer(s, e) + smooth_noise(rng, n, 0.003, 4)
    return pts, e, rng
