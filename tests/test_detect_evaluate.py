"""Evaluator: hand-computed VOC cases and agreement with pycocotools."""

from __future__ import annotations

import json

import numpy as np
import pytest

from doorlog.detect.evaluate import (
    ImageBoxes,
    ap_11_point,
    ap_101_point,
    ap_all_point,
    coco_map,
    evaluate,
    evaluate_class,
    load_folder_pair,
    match_detections,
    pr_curve,
)


def gt(*boxes, cls=0):
    b = np.asarray(boxes, np.float64).reshape(-1, 4)
    return ImageBoxes(b, np.full(len(b), cls), np.ones(len(b)))


def det(*rows):
    """rows: (x1, y1, x2, y2, score, cls)"""
    r = np.asarray(rows, np.float64).reshape(-1, 6)
    return ImageBoxes(r[:, :4], r[:, 5].astype(int), r[:, 4])


def test_duplicate_is_false_positive_and_11_point_differs():
    # image 0: one gt, a hit (0.9) and a duplicate of it (0.8); image 1: one gt, a hit (0.7)
    gts = [gt((0, 0, 0.2, 0.2)), gt((0.5, 0.5, 0.7, 0.7))]
    dets = [
        det((0, 0, 0.2, 0.2, 0.9, 0), (0.01, 0, 0.2, 0.2, 0.8, 0)),
        det((0.5, 0.5, 0.7, 0.7, 0.7, 0)),
    ]
    scores, tp, n_gt = match_detections(gts, dets, 0, 0.5)
    assert list(tp) == [True, False, True] and n_gt == 2
    r = evaluate_class(gts, dets, 0)
    # precision 1, 1/2, 2/3 at recall 1/2, 1/2, 1 -> all-point: 0.5 * 1 + 0.5 * 2/3
    assert r.ap == pytest.approx(0.5 + 0.5 * 2 / 3)
    # 11-point: recall 0..0.5 (6 points) precision 1, recall 0.6..1 (5 points) precision 2/3
    assert r.ap11 == pytest.approx((6 + 5 * 2 / 3) / 11)
    assert r.ap != pytest.approx(r.ap11)


def test_ties_keep_image_order():
    # equal scores: the false positive of image 0 comes before the hit in image 1
    gts = [gt(), gt((0, 0, 0.5, 0.5))]
    dets = [det((0.6, 0.6, 0.9, 0.9, 0.5, 0)), det((0, 0, 0.5, 0.5, 0.5, 0))]
    assert evaluate_class(gts, dets, 0).ap == pytest.approx(0.5)
    # the same detections, images swapped: the hit comes first
    assert evaluate_class(gts[::-1], dets[::-1], 0).ap == pytest.approx(1.0)


def test_image_without_predictions_lowers_recall():
    gts = [gt((0, 0, 0.5, 0.5)), gt((0.2, 0.2, 0.6, 0.6))]
    dets = [det((0, 0, 0.5, 0.5, 0.9, 0)), ImageBoxes(np.zeros((0, 4)), np.zeros(0, int))]
    r = evaluate_class(gts, dets, 0)
    assert r.ap == pytest.approx(0.5)
    assert r.ap11 == pytest.approx(6 / 11)


def test_iou_threshold_is_inclusive_and_wrong_class_does_not_match():
    gts = [gt((0, 0, 1, 1))]
    half = [det((0, 0, 0.5, 1, 0.9, 0))]  # IoU exactly 0.5
    assert evaluate_class(gts, half, 0, 0.5).ap == pytest.approx(1.0)
    assert evaluate_class(gts, half, 0, 0.51).ap == 0.0
    other = [det((0, 0, 1, 1, 0.9, 1))]
    assert evaluate_class(gts, other, 0).ap == 0.0


def test_best_gt_already_matched_is_a_duplicate_voc_rule():
    # det 2 overlaps gt A most (already taken by det 1) and gt B above 0.5: VOC counts it FP
    a, b = (0, 0, 10, 10), (1, 0, 11, 10)
    gts = [gt(a, b)]
    dets = [det((*a, 0.9, 0), (0.2, 0, 10.2, 10, 0.8, 0))]
    _, tp, _ = match_detections(gts, dets, 0, 0.5)
    assert list(tp) == [True, False]


def test_classes_without_ground_truth_are_left_out_of_map():
    gts = [gt((0, 0, 0.5, 0.5))]
    dets = [det((0, 0, 0.5, 0.5, 0.9, 0), (0.5, 0.5, 1, 1, 0.8, 2))]
    res = evaluate(gts, dets, ["door", "handle", "cabinet_door", "refrigerator_door"])
    assert list(res.classes) == ["door"]
    assert res.mAP == pytest.approx(1.0)
    assert res.coco_mAP == pytest.approx(1.0)


def test_ap_interpolations_on_a_known_curve():
    tp = np.array([True, False, True, False, False, True])
    p, r = pr_curve(tp, 4)
    # recall 1/4, 1/4, 2/4, 2/4, 2/4, 3/4; precision 1, 1/2, 2/3, 1/2, 2/5, 1/2
    assert ap_all_point(p, r) == pytest.approx(0.25 * 1 + 0.25 * 2 / 3 + 0.25 * 0.5)
    expected11 = (
        3 * 1 + 3 * (2 / 3) + 2 * 0.5 + 3 * 0
    ) / 11  # t=0..0.2, 0.3..0.5, 0.6..0.7, 0.8..1
    assert ap_11_point(p, r) == pytest.approx(expected11)


def _random_scene(rng, n_img=12, classes=2):
    """Well separated ground truth (a 3x3 grid of cells) and jittered, scored detections."""
    gts, dets = [], []
    for _ in range(n_img):
        cells = rng.choice(9, size=rng.integers(1, 5), replace=False)
        gb, gc, db, dc = [], [], [], []
        for cell in cells:
            x0, y0 = (cell % 3) / 3, (cell // 3) / 3
            w, h = rng.uniform(0.08, 0.2, 2)
            box = np.array([x0 + 0.05, y0 + 0.05, x0 + 0.05 + w, y0 + 0.05 + h])
            c = int(rng.integers(classes))
            gb.append(box)
            gc.append(c)
            for _ in range(rng.integers(0, 3)):  # hits, near misses and duplicates
                j = rng.normal(0, 0.012, 4)
                lo = np.array([x0, y0, x0, y0])
                db.append(np.clip(box + j, lo, lo + 0.32))
                dc.append(c if rng.random() < 0.85 else 1 - c)
        for _ in range(rng.integers(0, 2)):  # background false positives inside a cell
            cell = rng.integers(9)
            x0, y0 = (cell % 3) / 3 + 0.26, (cell // 3) / 3 + 0.26
            db.append(np.array([x0, y0, x0 + 0.05, y0 + 0.05]))
            dc.append(int(rng.integers(classes)))
        gts.append(ImageBoxes(np.array(gb), np.array(gc), np.ones(len(gb))))
        db = np.array(db).reshape(-1, 4)
        dets.append(ImageBoxes(db, np.array(dc, int), rng.uniform(0, 1, len(db))))
    return gts, dets


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_agrees_with_pycocotools(seed):
    rng = np.random.default_rng(seed)
    gts, dets = _random_scene(rng)
    for thr in (0.5, 0.75):
        ours = []
        for c in range(2):
            s, tp, n = match_detections(gts, dets, c, thr)
            if n:
                ours.append(ap_101_point(*pr_curve(tp, n)))
        assert coco_map(gts, dets, 2, iou_thrs=[thr]) == pytest.approx(np.mean(ours), abs=1e-9)
    thrs = np.linspace(0.5, 0.95, 10)
    per_t = []
    for t in thrs:
        per_c = []
        for c in range(2):
            s, tp, n = match_detections(gts, dets, c, t)
            if n:
                per_c.append(ap_101_point(*pr_curve(tp, n)))
        per_t.append(per_c)
    ours = np.mean(np.array(per_t), 0).mean()
    assert coco_map(gts, dets, 2) == pytest.approx(ours, abs=1e-9)


def _write(path, lines):
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text("".join(line + "\n" for line in lines))


def test_folders_missing_predictions_and_json(tmp_path):
    from typer.testing import CliRunner

    from doorlog.cli.main import app

    _write(tmp_path / "labels" / "a.txt", ["0 0.25 0.25 0.5 0.5", "1 0.8 0.8 0.1 0.1"])
    _write(tmp_path / "labels" / "b.txt", ["0 0.5 0.5 0.2 0.2"])
    _write(tmp_path / "pred" / "a.txt", ["0 0.25 0.25 0.5 0.5 0.9", "1 0.8 0.8 0.1 0.1 0.4"])
    names, gts, dets, warnings = load_folder_pair(tmp_path / "labels", tmp_path / "pred", 4)
    assert names == ["a", "b"] and len(dets[1].scores) == 0
    res = CliRunner().invoke(
        app, ["evaluate", "--labels", str(tmp_path), "--pred", str(tmp_path / "pred"), "--json"]
    )
    assert res.exit_code == 0, res.output
    out = json.loads(res.stdout)
    assert set(out) == {"iou", "classes", "mAP", "coco_mAP"}
    assert out["classes"]["door"] == {
        "ap": pytest.approx(0.5),
        "ap11": pytest.approx(6 / 11),
        "n_gt": 2,
    }
    assert out["classes"]["handle"]["ap"] == pytest.approx(1.0)
    assert out["mAP"] == pytest.approx(0.75)
    assert set(out["classes"]) == {"door", "handle"}


def test_plots_and_empty_prediction_folder(tmp_path):
    from typer.testing import CliRunner

    from doorlog.cli.main import app

    _write(tmp_path / "labels" / "a.txt", ["0 0.25 0.25 0.5 0.5"])
    (tmp_path / "pred").mkdir()
    res = CliRunner().invoke(
        app,
        [
            "evaluate",
            "--labels",
            str(tmp_path / "labels"),
            "--pred",
            str(tmp_path / "pred"),
            "--json",
            "--plots",
            str(tmp_path / "plots"),
        ],
    )
    assert res.exit_code == 0, res.output
    assert json.loads(res.stdout)["mAP"] == 0.0
    assert (tmp_path / "plots" / "pr_door.png").stat().st_size > 0
    assert "no .txt files" in res.stderr


def test_bad_label_line_names_file_and_line(tmp_path):
    from doorlog.detect.data import LabelError

    _write(tmp_path / "labels" / "a.txt", ["0 0.5 0.5 0.2 0.2", "7 0.5 0.5 0.2 0.2"])
    _write(tmp_path / "labels" / "b.txt", ["0 0.5 0.5 0.2"])
    _write(tmp_path / "labels" / "c.txt", ["0 0.5 x 0.2 0.2"])
    (tmp_path / "pred").mkdir()
    with pytest.raises(LabelError, match=r"a\.txt:2: invalid class id"):
        load_folder_pair(tmp_path / "labels", tmp_path / "pred", 4)
    (tmp_path / "labels" / "a.txt").unlink()
    with pytest.raises(LabelError, match=r"b\.txt:1: expected 5 fields"):
        load_folder_pair(tmp_path / "labels", tmp_path / "pred", 4)
    (tmp_path / "labels" / "b.txt").unlink()
    with pytest.raises(LabelError, match=r"c\.txt:1: not a number"):
        load_folder_pair(tmp_path / "labels", tmp_path / "pred", 4)
