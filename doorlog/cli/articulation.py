"""``doorlog fit``, ``doorlog prior build|eval`` and ``doorlog map add|show|lookup|plan``."""

from __future__ import annotations

import logging
import math
import sys
from pathlib import Path
from typing import Annotated, Any

import numpy as np
import typer

from doorlog.cli.jsonout import JsonOpt, emit
from doorlog.errors import DoorlogError

log = logging.getLogger("doorlog.articulation")

ConfigOpt = Annotated[
    Path | None,
    typer.Option("--config", "-c", help="YAML overrides of configs/articulation.yaml settings."),
]
SigmaOpt = Annotated[
    float | None, typer.Option("--sigma", help="Inlier noise standard deviation [m].")
]
ClassOpt = Annotated[
    str, typer.Option("--class", help="Door class: door, cabinet_door or refrigerator_door.")
]
MapOpt = Annotated[Path, typer.Option("--map", help="Semantic map Parquet file.")]


def _config(config: Path | None, sigma: float | None = None, orientation: bool | None = None):
    from doorlog.articulation.config import load_config

    cfg = load_config(config)
    if sigma is not None and not (math.isfinite(sigma) and sigma > 0):
        raise DoorlogError(f"--sigma must be a positive number, got {sigma}")
    return cfg.replace(sigma=sigma, use_orientation=orientation)


def _warn(messages: list[str], prefix: str = "") -> None:
    for msg in messages:
        print(f"doorlog: warning: {prefix}{msg}", file=sys.stderr)


def _fmt(v: float | None, spec: str = ".3f") -> str:
    return "-" if v is None or (isinstance(v, float) and not math.isfinite(v)) else format(v, spec)


# -------------------------------------------------------------------------------------------- fit
def fit(
    files: Annotated[list[str], typer.Argument(help="Trajectory files (text or Parquet).")],
    as_json: JsonOpt = False,
    sigma: SigmaOpt = None,
    orientation: Annotated[
        bool | None,
        typer.Option(
            "--orientation/--no-orientation",
            help="--orientation: also score the files' orientations in the likelihood; "
            "--no-orientation: ignore them. Default: they weigh the hand's turn and refine a "
            "hinge (docs/articulation.md).",
        ),
    ] = None,
    config: ConfigOpt = None,
) -> None:
    """Fit rigid, prismatic and revolute models to each trajectory and select one by BIC.

    Text files have whitespace columns ``x y z [qx qy qz qw] [...]`` (any suffix); Parquet files
    have columns x, y, z[, qx, qy, qz, qw][, stamp_ns]. With --json prints one JSON array, one
    object per file in input order: file, n, model, posterior, bic, params. A revolute fit of
    a file with orientations is refined on them (``refined``; docs/articulation.md).
    """
    from doorlog.articulation.hand_turn import use_hand
    from doorlog.articulation.select import fit_all
    from doorlog.articulation.trajectory_io import read_trajectory

    cfg = _config(config, sigma, orientation)
    results: list[dict[str, Any]] = []
    for f in files:
        traj = read_trajectory(f)
        try:
            ori = None if orientation is False else traj.orientations
            sel = fit_all(traj.positions, cfg, orientations=ori)
            sel = use_hand(sel, traj.positions, ori, cfg)
        except DoorlogError as exc:
            raise DoorlogError(f"{f}: {exc}") from exc
        _warn(traj.warnings)
        _warn(sel.warnings, f"{f}: ")
        results.append(sel.to_dict(file=f))
    if as_json:
        emit(results)
        return
    width = max([4, *(len(r["file"]) for r in results)])
    typer.echo(f"{'file':{width}s} {'n':>6s} {'model':10s} {'posterior':>9s} {'radius':>8s}")
    for r in results:
        radius = r["params"].get("radius")
        typer.echo(
            f"{r['file']:{width}s} {r['n']:6d} {r['model']:10s} "
            f"{r['posterior'][r['model']]:9.3f} {_fmt(radius):>8s}"
        )


# ------------------------------------------------------------------------------------------ prior
prior_app = typer.Typer(
    help="Priors from experience (Algorithm 6.2): build a store, evaluate with it.",
    no_args_is_help=True,
)


@prior_app.command("build")
def prior_build(
    files: Annotated[list[str], typer.Argument(help="Trajectories of past openings.")],
    store: Annotated[Path, typer.Option("--store", help="Prior store Parquet file.")],
    door_class: ClassOpt = "door",
    fresh: Annotated[bool, typer.Option("--fresh", help="Ignore an existing store.")] = False,
    sigma: SigmaOpt = None,
    config: ConfigOpt = None,
    as_json: JsonOpt = False,
) -> None:
    """Merge each trajectory into the store of its class by Algorithm 6.2 (or add it).

    Trajectories are expressed in their initial handle frame (shifted to start at the origin).
    An existing store is extended unless --fresh.
    """
    from doorlog.articulation.prior import PriorStore, check_class, to_handle_frame
    from doorlog.articulation.trajectory_io import read_trajectory

    cfg = _config(config, sigma)
    check_class(door_class)
    st = PriorStore.load(store, cfg) if store.exists() and not fresh else PriorStore(cfg)
    rng = np.random.default_rng(cfg.seed)
    added = []
    for f in files:
        traj = read_trajectory(f)
        _warn(traj.warnings)
        res = st.add(to_handle_frame(traj.positions), door_class, source=f, rng=rng)
        added.append({"file": f, "entry_id": res.entry_id, "merged": res.merged,
                      "model": res.model, "gain": res.gain, "refits": res.refits,
                      "candidates": res.candidates})  # fmt: skip
        if not as_json:
            action = "merged into entry" if res.merged else "new entry"
            typer.echo(
                f"{f}: {action} {res.entry_id} (model {res.model}, gain {_fmt(res.gain, '.1f')}, "
                f"{res.refits} joint refit(s) of {res.candidates})"
            )
    st.save(store)
    if as_json:
        emit({"store": store, "door_class": door_class, "files": added,
              "class_entries": len(st.entries[door_class]), "entries": len(st)})  # fmt: skip
        return
    typer.echo(f"{store}: {len(st.entries[door_class])} {door_class} entr(ies), {len(st)} in all")


@prior_app.command("eval")
def prior_eval(
    files: Annotated[
        list[str] | None, typer.Argument(help="Trajectories to evaluate (growing prefixes).")
    ] = None,
    store: Annotated[
        Path | None, typer.Option("--store", help="Prior store (omit: no prior).")
    ] = None,
    door_class: ClassOpt = "door",
    simulate: Annotated[
        bool,
        typer.Option("--simulate", help="Run the simulated-truth evaluation instead of files."),
    ] = False,
    trials: Annotated[int, typer.Option("--trials", help="Trials per simulated scenario.")] = 10,
    as_json: JsonOpt = False,
    sigma: SigmaOpt = None,
    config: ConfigOpt = None,
) -> None:
    """Posterior and parameters vs number of observations, without and with the prior.

    For each file: the model selected on growing prefixes alone and with Algorithm 6.2 against
    the store. With --simulate: doors and drawers with known truth under the balanced,
    revolute-heavy, prismatic-heavy and wrong-radius priors (accuracy and radius error).
    """
    from doorlog.articulation import evaluation as ev
    from doorlog.articulation.prior import (
        PriorStore,
        check_class,
        incremental_with_prior,
        to_handle_frame,
    )
    from doorlog.articulation.select import default_steps
    from doorlog.articulation.trajectory_io import read_trajectory

    cfg = _config(config, sigma)
    check_class(door_class)
    if simulate:
        if trials < 1:
            raise DoorlogError("--trials must be >= 1")
        aggs = ev.evaluate_with_priors(trials=trials, cfg=cfg)
        out = [
            {
                "scenario": a.name,
                "truth": a.truth,
                "n": a.ns.tolist(),
                "posterior_true": a.posterior_mean[a.truth].tolist(),
                "accuracy": a.accuracy.tolist(),
                "radius_error": [None if math.isnan(v) else v for v in a.radius_err_mean],
                "merged": a.merged.tolist(),
            }
            for a in aggs
        ]
        if as_json:
            emit(out)
            return
        for o in out:
            typer.echo(f"{o['scenario']} / true {o['truth']}")
            for i, n in enumerate(o["n"]):
                typer.echo(
                    f"  n={n:4d} p(true)={o['posterior_true'][i]:.3f} acc={o['accuracy'][i]:.2f}"
                    f" |dr|={_fmt(o['radius_error'][i])} merged={o['merged'][i]:.2f}"
                )
        return
    if not files:
        raise DoorlogError("give trajectory files to evaluate, or --simulate")
    st = PriorStore.load(store, cfg) if store is not None else None
    out = []
    for f in files:
        traj = read_trajectory(f)
        pts = to_handle_frame(traj.positions)
        ns = default_steps(len(pts), cfg.incremental_min_n, 12)
        plain = incremental_with_prior(pts, door_class, None, ns, cfg)
        with_p = incremental_with_prior(pts, door_class, st, ns, cfg) if st else plain
        out.append(
            {
                "file": f,
                "n": ns,
                "model": plain.best,
                "posterior": {k: v.tolist() for k, v in plain.posterior.items()},
                "model_prior": with_p.best,
                "posterior_prior": {k: v.tolist() for k, v in with_p.posterior.items()},
                "merged": with_p.merged.tolist(),
            }
        )
    if as_json:
        emit(out)
        return
    for o in out:
        typer.echo(o["file"])
        typer.echo(f"  {'n':>5s} {'alone':10s} {'p':>6s}   {'prior':10s} {'p':>6s} merged")
        for i, n in enumerate(o["n"]):
            a, b = o["model"][i], o["model_prior"][i]
            typer.echo(
                f"  {n:5d} {a:10s} {o['posterior'][a][i]:6.3f}   {b:10s} "
                f"{o['posterior_prior'][b][i]:6.3f} {'yes' if o['merged'][i] else 'no'}"
            )


# -------------------------------------------------------------------------------------------- map
map_app = typer.Typer(
    help="Semantic map of doors: add openings, show, look up, plan the next opening.",
    no_args_is_help=True,
)


def _door_dict(d) -> dict[str, Any]:
    return {
        "door_id": d.door_id,
        "door_class": d.door_class,
        "kind": d.kind,
        "handle": d.handle_position.tolist(),
        "hinge_side": d.signature.hinge_side if d.signature is not None else "",
        "model": d.model,
        "posterior": d.posterior,
        "params": d.params,
        "n": len(d.trajectory),
        "visits": d.visits,
    }


@map_app.command("add")
def map_add(
    file: Annotated[str, typer.Argument(help="Trajectory of the opening.")],
    map_path: MapOpt,
    door_class: ClassOpt = "door",
    door_id: Annotated[
        str | None, typer.Option("--id", help="Door id (default: the stored door it matches).")
    ] = None,
    handle: Annotated[
        str | None,
        typer.Option("--handle", help="Handle pose x,y,z[,qx,qy,qz,qw] (default: first point)."),
    ] = None,
    sigma: SigmaOpt = None,
    config: ConfigOpt = None,
    as_json: JsonOpt = False,
) -> None:
    """Fit an opening and add it to the map.

    It is a revisit of the stored door whose class, kind, model, hinge side, hinge line or
    direction and handle position all agree (docs/articulation.md, Revisits); else a new door.
    """
    from doorlog.articulation.semantic_map import SemanticMap, parse_pose
    from doorlog.articulation.trajectory_io import read_trajectory

    cfg = _config(config, sigma)
    smap = SemanticMap.load(map_path, cfg)
    traj = read_trajectory(file)
    _warn(traj.warnings)
    pos, quat = parse_pose(handle) if handle else (None, None)
    rec = smap.add(traj.positions, door_class, door_id, pos, quat)
    smap.save(map_path)
    if as_json:
        emit({**_door_dict(rec), "map": map_path, "doors": len(smap)})
        return
    typer.echo(
        f"{rec.door_id}: {rec.model} (posterior {rec.posterior:.3f}), visits {rec.visits}; "
        f"{len(smap)} door(s) in {map_path}"
    )


@map_app.command("show")
def map_show(map_path: MapOpt, as_json: JsonOpt = False) -> None:
    """List the doors of the map."""
    from doorlog.articulation.semantic_map import SemanticMap

    if not map_path.exists():
        raise DoorlogError(f"{map_path}: no such semantic map")
    smap = SemanticMap.load(map_path)
    doors = [_door_dict(d) for d in smap.doors.values()]
    if as_json:
        emit(doors)
        return
    for d in doors:
        radius = d["params"].get("radius")
        typer.echo(
            f"{d['door_id']:20s} {d['kind']:18s} {d['model']:10s} {d['hinge_side'] or '-':5s} "
            f"p={d['posterior']:.3f} r={_fmt(radius)} visits={d['visits']} "
            f"handle={np.round(d['handle'], 3).tolist()}"
        )


@map_app.command("lookup")
def map_lookup(
    map_path: MapOpt,
    pose: Annotated[str, typer.Option("--pose", help="Handle pose x,y,z[,qx,qy,qz,qw].")],
    door_class: Annotated[str | None, typer.Option("--class", help="Only this door class.")] = None,
    max_distance: Annotated[
        float | None, typer.Option("--max-distance", help="Fail beyond this distance [m].")
    ] = None,
    as_json: JsonOpt = False,
) -> None:
    """The stored door whose handle is nearest to a pose."""
    from doorlog.articulation.semantic_map import SemanticMap, parse_pose

    if not map_path.exists():
        raise DoorlogError(f"{map_path}: no such semantic map")
    pos, _ = parse_pose(pose)
    door = SemanticMap.load(map_path).lookup(pos, door_class, max_distance)
    if door is None:
        raise DoorlogError(f"no stored door near {pos.tolist()}")
    d = _door_dict(door)
    d["distance"] = float(np.linalg.norm(door.handle_position - pos))
    if as_json:
        emit(d)
        return
    typer.echo(f"{d['door_id']} ({d['model']}) at {d['distance']:.3f} m")


@map_app.command("plan")
def map_plan(
    map_path: MapOpt,
    pose: Annotated[str, typer.Option("--pose", help="Current handle pose x,y,z[,...].")],
    door_class: Annotated[str | None, typer.Option("--class", help="Only this door class.")] = None,
    steps: Annotated[int | None, typer.Option("--steps", help="Number of poses.")] = None,
    target: Annotated[
        float | None, typer.Option("--target", help="Final configuration (rad or m).")
    ] = None,
    out: Annotated[
        Path | None, typer.Option("--out", "-o", help="Write the plan (text or .parquet).")
    ] = None,
    as_json: JsonOpt = False,
) -> None:
    """Open-loop trajectory for the next opening of the nearest stored door."""
    from doorlog.articulation.semantic_map import SemanticMap, parse_pose
    from doorlog.articulation.trajectory_io import Trajectory, write_trajectory

    if not map_path.exists():
        raise DoorlogError(f"{map_path}: no such semantic map")
    if steps is not None and steps < 2:
        raise DoorlogError("--steps must be >= 2")
    pos, _ = parse_pose(pose)
    plan = SemanticMap.load(map_path).plan(pos, door_class, steps, target)
    if out is not None:
        write_trajectory(Trajectory(plan.positions, plan.orientations), out)
    if as_json:
        emit(
            {
                "door_id": plan.door_id,
                "model": plan.model,
                "configurations": plan.configurations,
                "positions": plan.positions,
            }
        )
        return
    typer.echo(f"# {plan.door_id} ({plan.model}): {len(plan.positions)} poses")
    for q, p in zip(plan.configurations, plan.positions, strict=True):
        typer.echo(f"{q: .4f} {p[0]: .4f} {p[1]: .4f} {p[2]: .4f}")


def register(app: typer.Typer) -> None:
    """Add ``fit`` and the ``prior`` and ``map`` command groups to the doorlog app."""
    app.command("fit")(fit)
    app.add_typer(prior_app, name="prior")
    app.add_typer(map_app, name="map")
