"""``report.md``: per door its class, model, parameters, posterior, unlatch result and
reachability, the scores against ground truth when the log has it, and PNG plots."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pandas as pd

from doorlog.outputs import ArticulationResult, GraspSummary, LogInfo, TrajectorySummary
from doorlog.report.scores import score_folder
from doorlog.report.tables import table_or_none
from doorlog.report.view import model_polyline
from doorlog.util.atomic import atomic_path


def _fmt(v) -> str:
    if isinstance(v, float | np.floating):
        return f"{v:.4g}"
    return str(v)


def markdown_table(df: pd.DataFrame) -> str:
    cols = list(df.columns)
    out = ["| " + " | ".join(map(str, cols)) + " |", "| " + " | ".join("---" for _ in cols) + " |"]
    for row in df.itertuples(index=False):
        out.append("| " + " | ".join(_fmt(v) for v in row) + " |")
    return "\n".join(out)


def door_table(folder: Path) -> pd.DataFrame:
    """One row per handle track seen (``ik.parquet``); the opened door carries model and unlatch."""
    ik = table_or_none(folder, "ik.parquet")
    art = ArticulationResult.load_or_none(folder)
    unl = table_or_none(folder, "unlatch.parquet")
    rep = table_or_none(folder, "replan_summary.parquet")
    traj = table_or_none(folder, "trajectory.parquet")
    rows = []
    opened = None
    if traj is not None and len(traj) and ik is not None and len(ik):
        start = traj[["x", "y", "z"]].to_numpy()[0]
        d = np.linalg.norm(ik[["handle_x", "handle_y", "handle_z"]].to_numpy() - start, axis=1)
        opened = int(ik.handle_id.iloc[int(np.argmin(d))]) if d.min() < 0.15 else None
    for r in ik.itertuples() if ik is not None else []:
        row = {
            "handle_id": int(r.handle_id),
            "class": r.door_class,
            "handle": r.orientation,
            "position": f"({r.handle_x:.2f}, {r.handle_y:.2f}, {r.handle_z:.2f})",
            "frames": int(r.n_frames),
            "reachable": bool(r.reachable),
            "opened": r.handle_id == opened,
        }
        rows.append(row)
    if not rows:
        rows.append({"handle_id": -1, "class": "?", "opened": True})
    df = pd.DataFrame(rows)
    sel = df.opened.astype(bool)
    model = art.model if art is not None else "none"
    params = art.params if art is not None else {}
    desc = ""
    if model == "revolute":
        desc = f"r={params['radius']:.3f} m, axis=({', '.join(f'{a:.2f}' for a in params['axis'])})"
    elif model == "prismatic":
        desc = f"dir=({', '.join(f'{a:.2f}' for a in params['direction'])}), travel={abs(np.diff(params['q_range'])[0]):.3f} m"
    df["model"] = np.where(sel, model, "")
    df["parameters"] = np.where(sel, desc, "")
    df["posterior"] = np.where(
        sel,
        f"{art.posterior[model]:.3f}" if art is not None and art.fitted else "",
        "",
    )
    u = unl.iloc[0] if unl is not None and len(unl) else None
    df["unlatch"] = np.where(sel, f"{u.mechanism}, {u.direction}" if u is not None else "", "")
    df["replan"] = np.where(sel, rep.status.iloc[0] if rep is not None and len(rep) else "", "")
    return df


def _save(fig, path: Path) -> None:
    with atomic_path(path) as tmp:
        fig.savefig(tmp, dpi=110, format="png")


def plots(folder: Path) -> list[str]:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    out = folder / "plots"
    out.mkdir(exist_ok=True)
    made = []
    traj = table_or_none(folder, "trajectory.parquet")
    art = ArticulationResult.load_or_none(folder)
    grasps = table_or_none(folder, "grasps.parquet")
    if traj is not None and len(traj):
        fig, ax = plt.subplots(figsize=(5, 5))
        if grasps is not None and len(grasps):
            g = grasps[grasps.status == "ok"]
            ax.scatter(g.handle_x, g.handle_y, s=4, c="0.7", label="handle detections")
        ax.plot(traj.x, traj.y, ".", ms=2, label=f"handle trajectory ({traj.source.iloc[0]})")
        if art is not None and art.moves:
            pts, axis = model_polyline(art.model, art.params)
            ax.plot(pts[:, 0], pts[:, 1], "r-", lw=1.5, label=f"fitted {art.model}")
            if axis is not None:
                ax.plot(*axis[:, :2].mean(0), "r+", ms=12, label="hinge axis")
        ax.set_aspect("equal")
        ax.set_xlabel("odom x [m]")
        ax.set_ylabel("odom y [m]")
        ax.legend(fontsize=7)
        ax.set_title("handle trajectory and model (top view)")
        fig.tight_layout()
        _save(fig, out / "trajectory.png")
        plt.close(fig)
        made.append("plots/trajectory.png")
    series = table_or_none(folder, "articulation_series.parquet")
    if series is not None and len(series):
        fig, ax = plt.subplots(figsize=(6, 3))
        for m in ("rigid", "prismatic", "revolute"):
            ax.plot(series.n, series[f"p_{m}"], marker=".", label=m)
        ax.set_xlabel("observations")
        ax.set_ylabel("posterior")
        ax.set_ylim(-0.05, 1.05)
        ax.legend()
        ax.set_title("model posterior as observations arrive")
        fig.tight_layout()
        _save(fig, out / "posterior.png")
        plt.close(fig)
        made.append("plots/posterior.png")
    wrench = table_or_none(folder, "wrench.parquet")
    phases = table_or_none(folder, "phases.parquet")
    if wrench is not None and len(wrench):
        t0 = wrench.stamp_ns.iloc[0]
        t = (wrench.stamp_ns - t0) / 1e9
        fig, (a1, a2) = plt.subplots(2, 1, figsize=(7, 4), sharex=True)
        a1.plot(t, wrench.fz, lw=0.8, label="force z (into the door)")
        a1.set_ylabel("N")
        a2.plot(t, wrench.tz, lw=0.8, c="C1", label="torque z")
        a2.set_ylabel("Nm")
        a2.set_xlabel("s")
        if phases is not None:
            for i, p in enumerate(phases.itertuples()):
                for a in (a1, a2):
                    a.axvspan(
                        (p.start_ns - t0) / 1e9,
                        (p.end_ns - t0) / 1e9,
                        color=f"C{i % 10}",
                        alpha=0.08,
                    )
                a1.text((p.start_ns - t0) / 1e9, a1.get_ylim()[1], p.phase, fontsize=7, va="top")
        a1.legend(fontsize=7)
        a2.legend(fontsize=7)
        fig.tight_layout()
        _save(fig, out / "wrench.png")
        plt.close(fig)
        made.append("plots/wrench.png")
    if (p := _replan_plot(folder, out, plt)) is not None:
        made.append(p)
    return made


def _replan_plot(folder: Path, out: Path, plt) -> str | None:
    """Clearance along the replanned opening (panel and scene), with the margin."""
    path = table_or_none(folder, "replan.parquet")
    rep = table_or_none(folder, "replan_summary.parquet")
    if path is None or not len(path) or path.clearance_m.isna().all():
        return None
    fig, ax = plt.subplots(figsize=(6, 3))
    ax.plot(path.fraction, path.panel_clearance_m, ".-", ms=3, label="to the door panel")
    ax.plot(path.fraction, path.scene_clearance_m, ".-", ms=3, label="to the scene map")
    ax.plot(path.fraction, path.unseen_clearance_m, ".-", ms=3, label="base to unseen floor")
    if rep is not None and len(rep) and pd.notna(rep.executed_min_clearance_m.iloc[0]):
        r = rep.iloc[0]
        ax.plot(r.executed_closest_fraction, r.executed_min_clearance_m, "kx", ms=8,
                label=f"executed: closest ({r.executed_closest_link})")  # fmt: skip
    ax.axhline(0.0, c="r", lw=0.8)
    ax.set_xlabel("fraction of the opening")
    ax.set_ylabel("clearance [m]")
    planner = rep.planner.iloc[0] if rep is not None and len(rep) else "?"
    ax.set_title(f"replanned opening ({planner}): robot clearance")
    ax.legend(fontsize=7)
    fig.tight_layout()
    _save(fig, out / "replan.png")
    plt.close(fig)
    return "plots/replan.png"


def _replan_lines(folder: Path) -> list[str]:
    """The replanned opening: planner, status, TSR error and clearance, planned vs executed."""
    rep = table_or_none(folder, "replan_summary.parquet")
    if rep is None or not len(rep):
        return []
    r = rep.iloc[0]
    lines = ["## Replanned opening", "", f"Status: {r.status}."]
    if pd.isna(r.planner):
        return lines + [""]
    lines.append(
        f"Planner: `{r.planner}`, {int(r.planned_n_waypoints)} waypoints, "
        f"{r.planned_planning_s:.2f} s; TSR error at most {r.planned_max_tsr_position_m * 1000:.2f} mm "
        f"/ {r.planned_max_tsr_rotation_deg:.3f} deg. Collision check: {r.collision_status}."
    )
    if pd.notna(r.planned_projection_min_clearance_m):
        what = ("", "panel_", "scene_", "unseen_", "hand_")
        rows = [
            (name, *(r[f"{prefix}min_{w}clearance_m"] for w in what))
            for name, prefix in (
                ("planned", "planned_"),
                ("projection planner", "planned_projection_"),
                ("executed", "executed_"),
            )
        ]
        cols = ["motion", "min clearance m", "to panel m", "to scene m", "base to unseen floor m",
                "hand to scene m"]  # fmt: skip
        lines += ["", markdown_table(pd.DataFrame(rows, columns=cols))]
        lines.append(
            f"\nDoor panel: {r.panel_source} ({r.panel_width_m:.2f} x {r.panel_height_m:.2f} m); "
            f"scene map: {int(r.map_voxels)} voxels from {int(r.map_frames)} depth frames."
        )
    return lines + [""]


def _scores_md(scores: dict) -> list[str]:
    lines = [
        "## Scores against ground truth",
        "",
        "| stage | measure | value |",
        "| --- | --- | --- |",
    ]
    for stage_name, vals in scores.items():
        if not isinstance(vals, dict):
            continue
        for k, v in vals.items():
            if isinstance(v, dict):
                v = ", ".join(f"{a}: {_fmt(b)}" for a, b in v.items())
            lines.append(f"| {stage_name} | {k} | {_fmt(v)} |")
    return lines


def _trajectory_line(summary: TrajectorySummary | None) -> str:
    """Where the handle trajectory came from, and its status (e.g. ``no grasp, nothing moved``)."""
    if summary is None:
        return "Handle trajectory: (not computed)."
    return f"Handle trajectory: {summary.source}: {summary.status}, {summary.n_points} points."


def _boxes_line(summary: GraspSummary | None) -> str:
    """Which boxes the grasp stage used: ``boxes: detections`` (the default) or ``boxes: truth``."""
    if summary is None:
        return "Grasp boxes: (grasp stage not run)."
    n = ", ".join(f"{v} {k}" for k, v in sorted(summary.boxes_by_source.items())) or "none"
    what = "the detector's" if summary.boxes == "detections" else "the simulator's ground truth"
    line = f"Grasp boxes: `boxes: {summary.boxes}` ({what}; {n}); {summary.status}"
    return line + (f": {summary.reason}." if summary.reason else ".")


def write_report(folder: Path, log: Path | None) -> dict:
    folder = Path(folder)
    info = LogInfo.load_or_none(folder)
    name, fmt, secs = (
        (info.path, info.format, info.duration_s) if info is not None else ("?", "?", 0.0)
    )
    scores = score_folder(folder, Path(log) if log else None)
    doors = door_table(folder)
    made = plots(folder)
    lines = [
        f"# doorlog report: {Path(name).name}",
        "",
        f"Log: `{name}` ({fmt}, {secs:.1f} s).",
        "",
        _boxes_line(GraspSummary.load_or_none(folder)),
        "",
        _trajectory_line(TrajectorySummary.load_or_none(folder)),
        "",
        "## Doors",
        "",
        markdown_table(doors) if len(doors) else "(none)",
        "",
        *_replan_lines(folder),
    ]
    if scores:
        lines += _scores_md({k: v for k, v in scores.items() if isinstance(v, dict)}) + [""]
    for p in made:
        lines += [f"![{Path(p).stem}]({p})", ""]
    with atomic_path(folder / "report.md") as tmp:
        tmp.write_text("\n".join(lines))
    with atomic_path(folder / "scores.json") as tmp:
        tmp.write_text(
            json.dumps(
                scores, indent=1, default=lambda o: o.item() if hasattr(o, "item") else str(o)
            )
        )
    return scores
