"""Reports of a training run: the learning curve (CSV + PNG) and the validation evaluation of a
checkpoint through the same path as ``doorlog detect`` + ``doorlog evaluate`` (PR curves, JSON).

    python -m doorlog.detect.report --history WORK/history.csv --data DIR [--weights W.pt]
        [--val-fraction 0.15] --out reports/detector
"""

from __future__ import annotations

import argparse
import csv
import json
import shutil
from pathlib import Path

from doorlog.util.atomic import atomic_path


def plot_learning_curve(history_csv: str | Path, png: str | Path) -> None:
    """Loss and validation mAP per epoch (PNG)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    with open(history_csv, newline="", encoding="utf-8") as f:
        rows = list(csv.DictReader(f))
    ep = [int(r["epoch"]) for r in rows]
    fig, ax = plt.subplots(figsize=(6, 4))
    ax.plot(ep, [float(r["loss"]) for r in rows], color="tab:blue", label="train loss")
    ax.set(xlabel="epoch", ylabel="train loss")
    ax2 = ax.twinx()
    ax2.plot(ep, [float(r["val_mAP"]) for r in rows], color="tab:red", label="val mAP@0.5 (VOC)")
    for k in rows[0]:
        if k.startswith("ap_"):
            ax2.plot(ep, [float(r[k] or 0) for r in rows], lw=0.8, ls="--", label=k[3:])
    ax2.set(ylabel="validation AP", ylim=(0, 1))
    ax2.legend(loc="upper left", fontsize=7)
    fig.tight_layout()
    with atomic_path(png) as tmp:
        fig.savefig(tmp, format="png", dpi=100)
    plt.close(fig)


def evaluate_on_val(
    data: Path, weights: Path | None, val_fraction: float, out: Path, engine: str = "auto"
) -> dict:
    """Detect on the validation part of ``data`` and evaluate; writes ``val_eval.json`` and
    PR curves in ``out``. Returns the JSON object."""
    from doorlog.detect.classes import CLASS_NAMES
    from doorlog.detect.data import YoloDataset, read_image
    from doorlog.detect.evaluate import ImageBoxes, evaluate, save_pr_plots
    from doorlog.detect.export import predictor_for

    val = YoloDataset.load(data, len(CLASS_NAMES), "val", val_fraction)
    pred = predictor_for(weights, engine)
    gts, dets = [], []
    for s in val.samples:
        im = read_image(s.path)
        d = pred([im])[0]
        h, w = im.shape[:2]
        gts.append(ImageBoxes.from_labels(s.labels))
        dets.append(ImageBoxes(d.boxes / [w, h, w, h], d.classes, d.scores))
    res = evaluate(gts, dets, CLASS_NAMES, 0.5)
    save_pr_plots(res, out)
    obj = res.to_json()
    obj["n_images"] = len(val)
    with atomic_path(out / "val_eval.json") as tmp:
        tmp.write_text(json.dumps(obj, indent=2) + "\n")
    return obj


def main() -> None:
    ap = argparse.ArgumentParser(description="learning curve and validation report of a run")
    ap.add_argument("--history", type=Path, required=True)
    ap.add_argument("--data", type=Path, default=None)
    ap.add_argument("--weights", type=Path, default=None)
    ap.add_argument("--val-fraction", type=float, default=0.15)
    ap.add_argument("--out", type=Path, default=Path("reports/detector"))
    a = ap.parse_args()
    a.out.mkdir(parents=True, exist_ok=True)
    shutil.copyfile(a.history, a.out / "learning_curve.csv")
    plot_learning_curve(a.history, a.out / "learning_curve.png")
    if a.data is not None:
        print(json.dumps(evaluate_on_val(a.data, a.weights, a.val_fraction, a.out)))


if __name__ == "__main__":
    main()
