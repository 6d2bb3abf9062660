"""Reports of a training run: the learning curve (CSV + PNG) and the validation evaluation of a
checkpoint through the same path as ``doorlog detect`` + ``doorlog evaluate`` (PR curves, JSON).

    python -m doorlog.detect.report [--history WORK/history.csv | --curve WORK/last.pt]
        [--weights W.pt] [--data DIR] [--val-fraction 0.15] --out reports/detector

Without ``--history`` the curve is the one stored in the checkpoint, stages of a fine-tuned
model (``doorlog train --init``) included, one after the other.
"""

from __future__ import annotations

import argparse
import csv
import json
from pathlib import Path
from typing import Any

from doorlog.util.atomic import atomic_path


def curve_rows(ckpt: dict[str, Any]) -> list[dict[str, Any]]:
    """Learning curve of a checkpoint and of the ones it was fine-tuned from, oldest first.

    Each row gets ``stage`` (1 = trained from scratch), ``img_size`` and a running ``epoch``; the
    stage's own epoch is ``stage_epoch``."""
    chain = [(ckpt["history"], int(ckpt["config"]["train"]["img_size"]))]
    p = ckpt.get("parent")
    while p:
        chain.append((p.get("history", []), int(p["img_size"])))
        p = p.get("parent")
    rows, offset = [], 0
    for stage, (hist, size) in enumerate(reversed(chain), start=1):
        for h in hist:
            r = {"epoch": offset + int(h["epoch"]), "stage": stage, "img_size": size}
            r["stage_epoch"] = int(h["epoch"])
            r.update({k: v for k, v in h.items() if k != "epoch"})
            rows.append(r)
        offset += len(hist)
    return rows


def read_history(path: str | Path) -> list[dict[str, Any]]:
    """Rows of a ``history.csv`` (numbers parsed)."""
    with open(path, newline="", encoding="utf-8") as f:
        rows = list(csv.DictReader(f))
    return [{k: (float(v) if v not in ("", None) else 0.0) for k, v in r.items()} for r in rows]


def write_curve_csv(rows: list[dict[str, Any]], path: str | Path) -> None:
    """Learning curve CSV, one row per epoch (the layout of ``history.csv``)."""
    from doorlog.detect.train import write_history

    write_history(rows, path)


def plot_learning_curve(rows: list[dict[str, Any]], png: str | Path) -> None:
    """Loss and validation mAP per epoch (PNG); a dotted line where a fine-tuning stage starts."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    ep = [int(r["epoch"]) for r in rows]
    fig, ax = plt.subplots(figsize=(7, 4))
    ax.plot(ep, [float(r["loss"]) for r in rows], color="tab:blue", label="train loss")
    ax.set(xlabel="epoch", ylabel="train loss")
    ax2 = ax.twinx()
    ax2.plot(ep, [float(r["val_mAP"]) for r in rows], color="tab:red", label="val mAP@0.5 (VOC)")
    for k in rows[0]:
        if k.startswith("ap_"):
            ax2.plot(ep, [float(r.get(k) or 0) for r in rows], lw=0.8, ls="--", label=k[3:])
    for a, b in zip(rows, rows[1:], strict=False):
        if b.get("stage", 1) != a.get("stage", 1):
            ax2.axvline(b["epoch"] - 0.5, color="grey", ls=":", lw=1)
            ax2.text(b["epoch"], 0.95, f" {int(b['img_size'])} px", fontsize=7, va="top")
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
    ap.add_argument("--history", type=Path, default=None, help="a history.csv to plot")
    ap.add_argument(
        "--curve",
        type=Path,
        default=None,
        help="checkpoint whose stored curve to plot, e.g. WORK/last.pt (default: --weights)",
    )
    ap.add_argument("--data", type=Path, default=None)
    ap.add_argument("--weights", type=Path, default=None)
    ap.add_argument("--val-fraction", type=float, default=0.15)
    ap.add_argument("--out", type=Path, default=Path("reports/detector"))
    a = ap.parse_args()
    a.out.mkdir(parents=True, exist_ok=True)
    if a.history is not None:
        rows = read_history(a.history)
    else:
        from doorlog.detect.infer import default_weights, load_checkpoint

        rows = curve_rows(load_checkpoint(a.curve or a.weights or default_weights()))
    write_curve_csv(rows, a.out / "learning_curve.csv")
    plot_learning_curve(rows, a.out / "learning_curve.png")
    if a.data is not None:
        print(json.dumps(evaluate_on_val(a.data, a.weights, a.val_fraction, a.out)))


if __name__ == "__main__":
    main()
