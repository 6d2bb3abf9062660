"""The scorer against hand-built truth: estimated handles matched to true ones by position in
odom (never by the box they came from), found / missed / spurious, and VOC difficult boxes."""

from __future__ import annotations

import numpy as np
import pandas as pd
import pytest

from doorlog.detect.evaluate import ImageBoxes, evaluate
from doorlog.report.scores import detection_scores, grasp_scores, match_handles
from doorlog.schemas import GRASPS, TRUTH_BOXES, TRUTH_DOORS

STAMPS = [1_000, 2_000, 3_000, 4_000]
# two handles 8 cm apart (a double cabinet) and one far away
TRUE = {
    "left/handle": np.array([2.0, 0.04, 0.8]),
    "right/handle": np.array([2.0, -0.04, 0.8]),
    "far/handle": np.array([2.0, 1.5, 0.8]),
}


def truth_boxes(visible_px: int = 400) -> pd.DataFrame:
    rows = []
    for k, s in enumerate(STAMPS):
        for oid, c in TRUE.items():
            rows.append({
                "frame": k, "stamp_ns": s, "object_id": oid, "door_id": oid.split("/")[0],
                "cls": "handle", "x0": 10.0, "y0": 10.0, "x1": 30.0, "y1": 50.0,
                "vx0": 10, "vy0": 10, "vx1": 30, "vy1": 50, "visible_px": visible_px,
                "visible_fraction": 0.9, "truncated": False, "cx": c[0], "cy": c[1], "cz": c[2],
                "nx": 1.0, "ny": 0.0, "nz": 0.0,
            })  # fmt: skip
    return TRUTH_BOXES.complete(rows)


def truth_doors() -> pd.DataFrame:
    rows = [
        {"door_id": oid.split("/")[0], "handle_id": oid, "is_target": oid == "left/handle",
         "handle_orientation": "vertical", "cls": "cabinet_door", "joint": "revolute"}
        for oid in TRUE
    ]  # fmt: skip
    return TRUTH_DOORS.complete(rows)


def grasp_rows(tracks: dict[int, tuple[np.ndarray, str]], object_id: str = "") -> pd.DataFrame:
    rows = []
    for s in STAMPS:
        for hid, (p, orient) in tracks.items():
            rows.append({
                "stamp_ns": s, "det_index": hid, "handle_id": hid, "object_id": object_id,
                "source": "detector", "score": 0.9, "door_index": 0, "door_class": "cabinet_door",
                "orientation": orient, "handle_x": p[0], "handle_y": p[1], "handle_z": p[2],
                "normal_x": 1.0, "normal_y": 0.0, "normal_z": 0.0, "status": "ok", "detail": "",
            })  # fmt: skip
    return GRASPS.complete(rows)


def test_matching_by_position_one_to_one():
    # two estimates 1 cm off two true handles 8 cm apart: each gets its own, not the nearest twice
    g = grasp_rows(
        {
            0: (TRUE["left/handle"] + [0.0, -0.01, 0.0], "vertical"),
            1: (TRUE["right/handle"] + [0.0, 0.01, 0.0], "vertical"),
        },
        object_id="right/handle",  # a wrong box identity is ignored: only positions count
    )
    m = match_handles(g, truth_boxes())
    assert list(m[g.handle_id == 0].unique()) == ["left/handle"]
    assert list(m[g.handle_id == 1].unique()) == ["right/handle"]


def test_found_missed_spurious_and_errors():
    g = grasp_rows(
        {
            0: (TRUE["left/handle"] + [0.0, 0.0, 0.012], "vertical"),
            1: (np.array([3.0, 0.0, 0.8]), "horizontal"),  # nothing there
            2: (TRUE["far/handle"] + [0.005, 0.0, 0.0], "horizontal"),  # wrong orientation
        }
    )
    s = grasp_scores(g, truth_boxes(), truth_doors())
    assert (s["handles_in_view"], s["tracks"]) == (3, 3)
    assert (s["found"], s["missed"], s["spurious"], s["duplicate"]) == (2, 1, 1, 0)
    assert s["target_found"] and s["target_orientation_correct"]
    assert s["orientation_correct"] == pytest.approx(0.5)
    assert s["target_median_position_error_m"] == pytest.approx(0.012)
    assert s["median_position_error_m"] == pytest.approx(0.0085)  # of 1.2 and 0.5 cm
    # the same estimates from truth boxes (object ids set) score the same
    g2 = g.assign(object_id="left/handle", source="truth")
    assert grasp_scores(g2, truth_boxes(), truth_doors()) == s


def test_handles_barely_visible_are_not_in_view():
    s = grasp_scores(grasp_rows({}), truth_boxes(visible_px=10), truth_doors())
    assert s["handles_in_view"] == 0 and s["missed"] == 0 and not s["target_found"]


def test_difficult_truth_is_neither_hit_nor_miss():
    gt = [
        ImageBoxes(
            np.array([[0, 0, 10, 10], [20, 20, 30, 30.0]]),
            np.array([1, 1]),
            difficult=np.array([False, True]),
        )
    ]
    hit_both = ImageBoxes(
        np.array([[0, 0, 10, 10], [20, 20, 30, 30.0]]), np.array([1, 1]), np.array([0.9, 0.8])
    )
    hit_easy = ImageBoxes(np.array([[0, 0, 10, 10.0]]), np.array([1]), np.array([0.9]))
    for d in (hit_both, hit_easy):
        r = evaluate(gt, [d], coco=False)
        assert r.classes["handle"].n_gt == 1 and r.classes["handle"].ap == pytest.approx(1.0)
    plain = [ImageBoxes(gt[0].boxes, gt[0].classes)]  # without the flag: a miss
    assert evaluate(plain, [hit_easy], coco=False).classes["handle"].ap == pytest.approx(0.5)


def test_detection_scores_count_under_30_percent_visible_as_difficult():
    b = truth_boxes()
    b = b[b.stamp_ns == STAMPS[0]].copy()
    b.loc[b.object_id == "far/handle", "visible_fraction"] = 0.2
    d = pd.DataFrame(
        {"stamp_ns": [STAMPS[0]] * 2, "class": ["handle"] * 2, "score": [0.9, 0.8],
         "x1": [10.0, 10.0], "y1": [10.0, 10.0], "x2": [30.0, 30.0], "y2": [50.0, 50.0]}
    )  # fmt: skip
    s = detection_scores(d, b)
    assert s["n_difficult"] == 1 and s["n_gt"]["handle"] == 2
