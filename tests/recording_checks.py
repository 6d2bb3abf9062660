"""Read a ``doorlog view`` recording back with rerun's own reader and check it against the
output folder it was made from (shared by the pipeline test and the wheel test)."""

from __future__ import annotations

import math
from collections import Counter
from pathlib import Path

import numpy as np
import pandas as pd

from doorlog.report.view import DEPTH_EVERY, TIMELINE


def read_recording(path: Path):
    """Rows per entity, column names per entity, the blueprint's views (kind -> origins), and
    the timestamped translations of the robot's links."""
    from rerun.chunk import RrdReader

    reader = RrdReader(path)
    rows: Counter = Counter()
    columns: dict[str, set[str]] = {}
    links: dict[str, list[tuple[int, list[float]]]] = {}
    stamps: dict[str, list[int]] = {}
    for chunk in reader.stream():
        e = chunk.entity_path
        rows[e] += chunk.num_rows
        batch = chunk.to_record_batch()
        columns.setdefault(e, set()).update(batch.schema.names)
        if TIMELINE in batch.schema.names:
            stamps.setdefault(e, []).extend(batch.column(TIMELINE).cast("int64").to_pylist())
        if e.startswith("/world/robot/links/") and "Transform3D:translation" in batch.schema.names:
            t = batch.column(TIMELINE).cast("int64").to_pylist()
            xyz = batch.column("Transform3D:translation").to_pylist()
            links.setdefault(e.rsplit("/", 1)[1], []).extend(
                (ti, v[0]) for ti, v in zip(t, xyz, strict=True)
            )
    views: dict[str, set[str]] = {}
    for bp in reader.blueprints():
        for chunk in reader.stream(store=bp):
            batch = chunk.to_record_batch()
            if "ViewBlueprint:class_identifier" in batch.schema.names:
                kind = batch.column("ViewBlueprint:class_identifier").to_pylist()[0][0]
                origin = batch.column("ViewBlueprint:space_origin").to_pylist()[0][0]
                views.setdefault(kind, set()).add(origin)
    return rows, columns, views, links, stamps


def check_recording(path: Path, out: Path, log: Path) -> Counter:
    """Assert what a roboticist expects of the recording of ``out`` (made from ``log``)."""
    from doorlog.io import open_log
    from doorlog.robot.description import resolve

    rows, columns, views, links, stamps = read_recording(path)
    frames = pd.read_parquet(out / "frames.parquet")
    # everything on the log's own clock (not the time the recording was made)
    assert sorted(stamps["/world/camera/image/rgb"]) == sorted(frames.stamp_ns)
    grasps = pd.read_parquet(out / "grasps.parquet")
    ok = grasps[grasps.status == "ok"]
    if len(ok):
        assert sorted(stamps["/world/handles"]) == sorted(set(ok.stamp_ns))
    # one camera entity: its pose, the pinhole, and the image plane's RGB, depth and boxes
    assert rows["/world/camera"] == int(frames.cam_x.notna().sum())
    assert "Pinhole:image_from_camera" in columns["/world/camera/image"]
    assert rows["/world/camera/image/rgb"] == len(frames)
    assert rows["/world/camera/image/depth"] == math.ceil(len(frames) / DEPTH_EVERY)
    assert {"DepthImage:buffer", "DepthImage:meter"} <= columns["/world/camera/image/depth"]
    dets = pd.read_parquet(out / "detections.parquet")
    assert rows["/world/camera/image/boxes"] == dets.stamp_ns.nunique()
    # the robot: every link of the log's URDF, posed over time
    with open_log(log) as reader:
        urdf_links = set(resolve(reader, "/robot_description").model().poses({}))
    assert set(links) == urdf_links
    n = {len(v) for v in links.values()}
    assert len(n) == 1 and n.pop() > 10 and rows["/world/robot/skeleton"] > 10
    # the hand link agrees with the palm the trajectory stage found by FK of the same joints
    traj = pd.read_parquet(out / "robot_trajectory.parquet").set_index("stamp_ns")
    palm = {t: xyz for t, xyz in links["hand_palm_link"] if t in traj.index}
    assert bool(palm) == bool(len(traj))
    if palm:
        got = np.array(list(palm.values()))
        want = traj.loc[list(palm), ["palm_x", "palm_y", "palm_z"]].to_numpy()
        np.testing.assert_allclose(got, want, atol=1e-4)
    # plots sent as columns
    wrench = pd.read_parquet(out / "wrench.parquet")
    assert rows["/plots/wrench/fz"] == rows["/plots/wrench/tz"] == len(wrench)
    series = pd.read_parquet(out / "articulation_series.parquet")
    assert rows["/plots/posterior/revolute"] == len(series)
    # the default blueprint: the 3-D scene, the camera view, wrench and posterior plots
    assert views["3D"] == {"world"} and views["2D"] == {"world/camera/image"}
    assert views["TimeSeries"] == {"plots/wrench", "plots/posterior"}
    return rows
