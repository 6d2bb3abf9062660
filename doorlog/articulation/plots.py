"""Thesis-style plots: posterior of each model (mean and two standard deviations over trials)
and the revolute radius error vs the number of observations."""

from __future__ import annotations

import os
from collections.abc import Sequence
from pathlib import Path

import numpy as np

from doorlog.articulation.evaluation import Aggregate
from doorlog.articulation.models import MODEL_NAMES
from doorlog.util.atomic import atomic_path

COLORS = {"rigid": "tab:gray", "prismatic": "tab:blue", "revolute": "tab:red"}


def _plt():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def plot_aggregate(agg: Aggregate, path: str | os.PathLike[str], title: str | None = None) -> Path:
    """Posterior (mean +- 2 sd, clipped to [0, 1]) and, for a revolute truth, radius error."""
    plt = _plt()
    rows = 2 if agg.truth == "revolute" else 1
    fig, axes = plt.subplots(rows, 1, figsize=(6.4, 2.8 * rows + 0.4), sharex=True, squeeze=False)
    ax = axes[0, 0]
    for k in MODEL_NAMES:
        mu, sd = agg.posterior_mean[k], agg.posterior_std[k]
        ax.plot(agg.ns, mu, color=COLORS[k], label=k)
        ax.fill_between(
            agg.ns,
            np.clip(mu - 2 * sd, 0, 1),
            np.clip(mu + 2 * sd, 0, 1),
            color=COLORS[k],
            alpha=0.15,
        )
    if agg.merged.size and np.any(agg.merged > 0):
        ax.plot(agg.ns, agg.merged, "k:", lw=1, label="merged with prior")
    ax.set_ylim(-0.02, 1.02)
    ax.set_ylabel("posterior")
    ax.legend(loc="center right", fontsize=8)
    ax.set_title(title or f"{agg.name}: true model {agg.truth}", fontsize=10)
    ax.grid(alpha=0.3)
    if rows == 2:
        ax2 = axes[1, 0]
        mu, sd = agg.radius_err_mean, agg.radius_err_std
        ax2.plot(agg.ns, mu, color="tab:red")
        ax2.fill_between(
            agg.ns, np.maximum(mu - 2 * sd, 0), mu + 2 * sd, color="tab:red", alpha=0.15
        )
        ax2.set_ylabel("|radius error| [m]")
        ax2.set_yscale("symlog", linthresh=0.01)
        ax2.grid(alpha=0.3)
    axes[-1, 0].set_xlabel("number of observations")
    axes[-1, 0].set_xscale("log")
    fig.tight_layout()
    with atomic_path(path) as tmp:
        fig.savefig(tmp, format="png", dpi=110)
    plt.close(fig)
    return Path(path)


def plot_noise_sweep(aggs: Sequence[Aggregate], path: str | os.PathLike[str]) -> Path:
    """Model accuracy, radius error and axis error vs n, one colour per noise level (solid: door,
    dashed: drawer)."""
    plt = _plt()
    fig, axes = plt.subplots(1, 3, figsize=(13, 3.6))
    labels = list(dict.fromkeys(a.name.split(" ", 1)[-1] for a in aggs))
    cmap = plt.get_cmap("viridis", max(len(labels), 2))
    for agg in aggs:
        style = "-" if agg.truth == "revolute" else "--"
        color = cmap(labels.index(agg.name.split(" ", 1)[-1]))
        kw = {"color": color, "label": agg.name}
        axes[0].plot(agg.ns, agg.accuracy, style, **kw)
        if agg.truth == "revolute":
            axes[1].plot(agg.ns, agg.radius_err_mean, style, **kw)
        axes[2].plot(agg.ns, agg.axis_err_mean, style, **kw)
    axes[0].set_ylabel("model accuracy")
    axes[1].set_ylabel("mean |radius error| [m] (door)")
    axes[1].set_yscale("log")
    axes[2].set_ylabel("mean axis / direction error [deg]")
    axes[2].set_yscale("log")
    for ax in axes:
        ax.set_xscale("log")
        ax.set_xlabel("number of observations")
        ax.grid(alpha=0.3)
    axes[0].legend(fontsize=7)
    fig.tight_layout()
    with atomic_path(path) as tmp:
        fig.savefig(tmp, format="png", dpi=110)
    plt.close(fig)
    return Path(path)
