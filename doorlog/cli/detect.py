"""Detector commands: ``train``, ``detect``, ``evaluate``, ``export``.

Heavy imports (torch, cv2) happen inside the commands so ``doorlog --help`` stays fast.
"""

from __future__ import annotations

import logging
import os
from pathlib import Path

import typer

from doorlog.cli.jsonout import JsonOpt, emit
from doorlog.errors import DoorlogError

log = logging.getLogger(__name__)


def train_cmd(
    data: list[Path] = typer.Option(
        ..., "--data", help="YOLO dataset folder (images/, labels/); repeat to mix."
    ),
    out: Path = typer.Option(
        ..., "--out", "-o", help="Best checkpoint (compact, fp16 EMA weights)."
    ),
    val_fraction: float | None = typer.Option(
        None, "--val-fraction", help="Part held out for validation (by file-name hash)."
    ),
    epochs: int | None = typer.Option(None, "--epochs", help="Number of epochs."),
    img_size: int | None = typer.Option(
        None, "--img-size", help="Square training image size (multiple of 32)."
    ),
    batch_size: int | None = typer.Option(None, "--batch-size", help="Images per step."),
    config: Path | None = typer.Option(
        None, "--config", "-c", help="Detector YAML (default: built-in = configs/detector.yaml)."
    ),
    work_dir: Path | None = typer.Option(
        None, "--work-dir", help="Where last.pt and history.csv go (default: OUT stem + _work)."
    ),
    resume: Path | None = typer.Option(
        None, "--resume", help="Continue from a full (last.pt) or compact checkpoint."
    ),
    init: Path | None = typer.Option(
        None,
        "--init",
        help="Fine-tune: start from these weights with a fresh optimiser and schedule.",
    ),
    lr: float | None = typer.Option(None, "--lr", help="Peak learning rate (default: config)."),
    threads: int | None = typer.Option(
        None, "--threads", help="torch CPU threads (default from config: 1)."
    ),
    max_steps: int | None = typer.Option(
        None, "--max-steps", help="Stop after this many steps (smoke tests)."
    ),
    no_progress: bool = typer.Option(False, "--no-progress", help="No progress bar."),
    time_limit: float | None = typer.Option(
        None, "--time-limit", help="Minutes: fewer epochs (same schedule shape) to end in time."
    ),
    as_json: JsonOpt = False,
) -> None:
    """Train the door/handle detector on YOLO folders; validation mAP is printed after each epoch."""
    from doorlog.detect.config import load_config
    from doorlog.detect.train import train

    cfg = load_config(config)
    tc = cfg.train
    if val_fraction is not None:
        if not 0.0 <= val_fraction < 1.0:
            raise DoorlogError("--val-fraction must be in [0, 1)")
        tc.val_fraction = val_fraction
    if epochs is not None:
        if epochs < 1:
            raise DoorlogError("--epochs must be at least 1")
        tc.epochs = epochs
    if img_size is not None:
        if img_size < 32 or img_size % 32:
            raise DoorlogError("--img-size must be a positive multiple of 32")
        tc.img_size = img_size
        cfg.infer.img_size = img_size
    if batch_size is not None:
        if batch_size < 2:
            raise DoorlogError("--batch-size must be at least 2")
        tc.batch_size = batch_size
    if threads is not None:
        tc.threads = threads
    if lr is not None:
        if not lr > 0:
            raise DoorlogError("--lr must be positive")
        tc.lr = lr
    res = train(
        cfg,
        list(data),
        out,
        work_dir,
        resume,
        max_steps,
        progress=not no_progress,
        time_limit_s=time_limit * 60 if time_limit is not None else None,
        init=init,
    )
    if as_json:
        emit({"weights": out, "best_map": res.best_map, "best_epoch": res.best_epoch,
              "epochs_done": res.epochs_done, "history": res.history})  # fmt: skip
        return
    typer.echo(f"best val mAP {res.best_map:.4f} at epoch {res.best_epoch}; weights: {out}")


def _build_detector(
    weights: Path | None,
    conf: float | None,
    iou: float | None,
    img_size: int | None,
    darknet_cfg: Path | None,
    darknet_weights: Path | None,
    max_det: int | None,
    engine: str = "auto",
):
    """(callable on BGR images, class names) for a checkpoint, an ONNX file or darknet files."""
    from doorlog.detect.classes import CLASS_NAMES, read_names

    if (darknet_cfg is None) != (darknet_weights is None):
        raise DoorlogError("--darknet-cfg and --darknet-weights go together")
    if darknet_cfg is not None:
        from doorlog.detect.darknet import DarknetDetector

        det = DarknetDetector(
            darknet_cfg,
            darknet_weights,
            0.001 if conf is None else conf,
            0.6 if iou is None else iou,
            300 if max_det is None else max_det,
            img_size,
        )
        names_file = darknet_cfg.parent / "obj.names"
        names = list(read_names(str(names_file))) if names_file.is_file() else list(CLASS_NAMES)
        if len(names) != det.num_classes:
            names = [f"class{i}" for i in range(det.num_classes)]
        return det, names
    from doorlog.detect.export import predictor_for

    pred = predictor_for(weights, engine, img_size, conf, iou, max_det)
    return pred, pred.class_names


def _is_log(path: Path) -> bool:
    from doorlog.detect.data import IMAGE_EXTS

    if path.is_dir():
        return (path / "metadata.yaml").is_file()
    return path.suffix.lower() not in IMAGE_EXTS


def _yolo_lines(d, w: int, h: int) -> str:
    lines = []
    for (x1, y1, x2, y2), s, c in zip(d.boxes, d.scores, d.classes, strict=True):
        cx, cy, bw, bh = (x1 + x2) / 2 / w, (y1 + y2) / 2 / h, (x2 - x1) / w, (y2 - y1) / h
        lines.append(f"{int(c)} {cx:.6f} {cy:.6f} {bw:.6f} {bh:.6f} {s:.6f}\n")
    return "".join(lines)


def detect_cmd(
    input: Path = typer.Argument(
        ..., help="An image, a folder of images, or a log (MCAP, ROS 1 bag, ROS 2 bag folder)."
    ),
    out: Path = typer.Option(
        ...,
        "--out",
        "-o",
        help="Output folder: NAME.txt per image, or detections.parquet for a log.",
    ),
    weights: Path | None = typer.Option(
        None,
        "--weights",
        help="Checkpoint (.pt) or exported model (.onnx); default: the shipped model.",
    ),
    conf: float = typer.Option(
        0.25,
        "--conf",
        help="Score threshold, as the pipeline's and `doorlog grasp`'s; for mAP with "
        "`doorlog evaluate` keep nearly all boxes: 0.001.",
    ),
    iou_nms: float | None = typer.Option(
        None, "--iou-nms", help="NMS IoU threshold (default 0.6)."
    ),
    img_size: int | None = typer.Option(
        None, "--img-size", help="Network input size (default: the model's)."
    ),
    max_det: int | None = typer.Option(
        None, "--max-det", help="Most detections per image (default 300)."
    ),
    batch: int = typer.Option(8, "--batch-size", help="Images per forward pass."),
    darknet_cfg: Path | None = typer.Option(
        None, "--darknet-cfg", help="Darknet .cfg (the thesis's yolo-obj.cfg)."
    ),
    darknet_weights: Path | None = typer.Option(
        None, "--darknet-weights", help="Darknet .weights for --darknet-cfg."
    ),
    tta: bool = typer.Option(
        False, "--tta", help="Also run the flipped image (slower, slightly better)."
    ),
    engine: str = typer.Option(
        "auto",
        "--engine",
        help="auto (onnxruntime if installed, else torch), torch, onnxruntime, opencv.",
    ),
    threads: int = typer.Option(
        1, "--threads", help="CPU threads (1 is fastest on a busy 2-core machine; 0: all cores)."
    ),
    as_json: JsonOpt = False,
) -> None:
    """Detect doors, handles, cabinet and refrigerator doors.

    Images: one ``NAME.txt`` per image in OUT, lines ``class cx cy w h conf`` (relative).
    Logs: ``OUT/detections.parquet`` with ``stamp_ns, class, score, x1, y1, x2, y2`` (pixels).
    """

    if not input.exists():
        raise DoorlogError(f"{input}: no such file or directory")
    if not 0.0 <= conf <= 1.0:
        raise DoorlogError("--conf must be in [0, 1]")
    if iou_nms is not None and not 0.0 < iou_nms <= 1.0:
        raise DoorlogError("--iou-nms must be in (0, 1]")
    if batch < 1:
        raise DoorlogError("--batch-size must be at least 1")
    if threads < 0:
        raise DoorlogError("--threads must be >= 0")
    import cv2
    import torch

    cv2.setNumThreads(1)
    torch.set_num_threads(threads or (os.cpu_count() or 1))
    os.environ["DOORLOG_ONNX_THREADS"] = str(threads)
    det, names = _build_detector(
        weights, conf, iou_nms, img_size, darknet_cfg, darknet_weights, max_det, engine
    )
    if tta:
        if darknet_cfg is not None:
            raise DoorlogError("--tta works with doorlog models, not darknet ones")
        det.tta = True
    out.mkdir(parents=True, exist_ok=True)
    if _is_log(input):
        res = _detect_log(input, out, det, list(names), conf, batch)
        line = f"{res['detections']} detections in {res['out']}"
    else:
        written, skipped = _detect_images(input, out, det, batch)
        res = {"out": out, "prediction_files": written, "skipped": skipped}
        line = f"{written} prediction files in {out}" + (
            f" ({skipped} unreadable images skipped)" if skipped else ""
        )
    if as_json:
        emit(res)
        return
    typer.echo(line)


def _detect_log(input: Path, out: Path, det, names: list[str], conf: float, batch: int) -> dict:
    """``OUT/detections.parquet`` of a log, by the pipeline's detect path; returns the figures."""
    from doorlog.detect.logs import detect_log

    path = out / "detections.parquet"
    df = detect_log(
        input,
        path,
        conf=conf,  # the detector already applied it
        batch=batch,
        detector=det,
        class_names=names,
        warn=lambda w: typer.echo(f"warning: {w}", err=True),
    )
    return {
        "out": path,
        "detections": len(df),
        "frames_with_boxes": int(df["stamp_ns"].nunique()),
        "per_class": df["class"].value_counts().to_dict(),
    }


def _detect_images(input: Path, out: Path, det, batch: int) -> tuple[int, int]:
    """One ``NAME.txt`` per image of ``input`` (a file or a folder) in ``out``; returns the
    files written and the unreadable images skipped."""
    from tqdm import tqdm

    from doorlog.detect.data import list_images, read_image
    from doorlog.util.atomic import atomic_path

    paths = [input] if input.is_file() else list_images(input)
    if not paths:
        raise DoorlogError(f"no images in {input}")
    stems = [p.stem for p in paths]
    if len(set(stems)) != len(stems):
        raise DoorlogError(f"{input} holds images with the same name and different extensions")
    skipped = written = 0
    bar = tqdm(total=len(paths), desc="detect", unit="img", disable=len(paths) < 20 or None)
    for i in range(0, len(paths), batch):
        chunk, imgs = [], []
        for p in paths[i : i + batch]:
            try:
                imgs.append(read_image(p))
                chunk.append(p)
            except DoorlogError as exc:
                if input.is_file():
                    raise
                typer.echo(f"doorlog: warning: {exc}; skipped", err=True)
                skipped += 1
        for p, im, d in zip(chunk, imgs, det(imgs), strict=True):
            h, w = im.shape[:2]
            with atomic_path(out / f"{p.stem}.txt") as tmp:
                tmp.write_text(_yolo_lines(d, w, h), encoding="utf-8")
            written += 1
        bar.update(len(paths[i : i + batch]))
    bar.close()
    return written, skipped


def evaluate_cmd(
    labels: Path = typer.Option(
        ..., "--labels", help="Ground-truth labels folder (or a dataset folder with labels/)."
    ),
    pred: Path = typer.Option(
        ..., "--pred", help="Predictions folder (NAME.txt: class cx cy w h conf)."
    ),
    iou: float = typer.Option(0.5, "--iou", help="IoU threshold of a true positive."),
    as_json: JsonOpt = False,
    plots: Path | None = typer.Option(None, "--plots", help="Write a PR-curve PNG per class here."),
    coco: bool = typer.Option(True, "--coco/--no-coco", help="Also compute COCO mAP@[.5:.95]."),
) -> None:
    """VOC 2012 all-point AP and 11-point AP per class, mAP, and COCO mAP@[.5:.95] (pycocotools).

    Predictions should keep nearly every box (`doorlog detect --conf 0.001`): a folder whose
    lowest score is 0.1 or more gets a warning, since a threshold cuts the PR curve short.
    """
    from doorlog.detect.classes import CLASS_NAMES
    from doorlog.detect.evaluate import evaluate, load_folder_pair, save_pr_plots

    if not 0.0 < iou <= 1.0:
        raise DoorlogError("--iou must be in (0, 1]")
    _, gts, dets, warnings = load_folder_pair(labels, pred, len(CLASS_NAMES))
    for w in warnings:
        typer.echo(f"doorlog: warning: {w}", err=True)
    res = evaluate(gts, dets, CLASS_NAMES, iou, coco=coco)
    if plots is not None:
        save_pr_plots(res, plots)
    if as_json:
        emit(res.to_json())  # a NaN COCO mAP (no ground truth) becomes null
        return
    typer.echo(f"{'class':<20} {'n_gt':>6} {'AP':>7} {'AP11':>7}")
    for name, r in res.classes.items():
        typer.echo(f"{name:<20} {r.n_gt:>6} {r.ap:>7.4f} {r.ap11:>7.4f}")
    typer.echo(f"mAP@{iou:g} (VOC all-point): {res.mAP:.4f}")
    if res.coco_mAP is not None:
        typer.echo(f"COCO mAP@[.5:.95]: {res.coco_mAP:.4f}")


def export_cmd(
    out: Path = typer.Option(..., "--out", "-o", help="Output .onnx file."),
    weights: Path | None = typer.Option(
        None, "--weights", help="Checkpoint to export (default: the shipped model)."
    ),
    img_size: int | None = typer.Option(
        None, "--img-size", help="Input size (default: the model's)."
    ),
    as_json: JsonOpt = False,
) -> None:
    """Export a detector checkpoint to ONNX (use it with `doorlog detect --weights M.onnx`)."""
    from doorlog.detect.export import export_onnx
    from doorlog.detect.infer import default_weights

    if img_size is not None and (img_size < 32 or img_size % 32):
        raise DoorlogError("--img-size must be a positive multiple of 32")
    p = export_onnx(weights or default_weights(), out, img_size)
    if as_json:
        emit({"out": p, "bytes": p.stat().st_size})
        return
    typer.echo(f"wrote {p}")


def register(app: typer.Typer) -> None:
    """Add the detector commands to the ``doorlog`` app."""
    app.command("train")(train_cmd)
    app.command("detect")(detect_cmd)
    app.command("evaluate")(evaluate_cmd)
    app.command("export")(export_cmd)
