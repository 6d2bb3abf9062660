"""Training loop: AdamW, warmup + cosine schedule, EMA of weights, validation mAP every epoch,
resumable full checkpoints and a compact (fp16 EMA) checkpoint of the best epoch."""

from __future__ import annotations

import copy
import csv
import itertools
import logging
import math
import os
import sys
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import cv2
import numpy as np
import torch
from torch import nn

from doorlog.detect.config import DetectorConfig, ModelConfig, TrainConfig
from doorlog.detect.data import TrainAugmenter, YoloDataset, read_image
from doorlog.detect.evaluate import EvalResult, ImageBoxes, evaluate
from doorlog.detect.infer import CHECKPOINT_FORMAT, Predictor, float_state, load_checkpoint
from doorlog.detect.loss import DetectionLoss
from doorlog.detect.model import Detector
from doorlog.errors import DoorlogError
from doorlog.util.atomic import atomic_path

log = logging.getLogger(__name__)

HISTORY_FIELDS = [
    "epoch",
    "loss",
    "box",
    "cls",
    "lr",
    "val_mAP",
    "val_coco_mAP",
    "epoch_s",
    "wall_s",
    "train_img_s",
]


class EMA:
    """Exponential moving average of weights, decay ramped up as ``d * (1 - exp(-n / tau))``."""

    def __init__(self, model: nn.Module, decay: float, tau: float, updates: int = 0) -> None:
        self.module = copy.deepcopy(model).eval()
        for p in self.module.parameters():
            p.requires_grad_(False)
        self.decay, self.tau, self.updates = decay, tau, updates

    @torch.no_grad()
    def update(self, model: nn.Module) -> None:
        self.updates += 1
        d = self.decay * (1 - math.exp(-self.updates / self.tau))
        msd = model.state_dict()
        for k, v in self.module.state_dict().items():
            if v.dtype.is_floating_point:
                v.mul_(d).add_(msd[k].detach(), alpha=1 - d)
            else:
                v.copy_(msd[k])


@dataclass
class TrainResult:
    """Outcome of :func:`train`."""

    best_map: float
    best_epoch: int
    epochs_done: int
    history: list[dict[str, float]]


def collate(samples: list[tuple[np.ndarray, np.ndarray]]) -> tuple[torch.Tensor, torch.Tensor]:
    """Images (BGR uint8) -> ``(B, 3, S, S)`` float RGB; boxes -> ``(K, 6)`` (image, cls, xyxy)."""
    imgs = (
        np.stack([s[0][:, :, ::-1].transpose(2, 0, 1) for s in samples]).astype(np.float32) / 255.0
    )
    tg = [
        np.concatenate((np.full((len(b), 1), i, np.float32), b), 1)
        for i, (_, b) in enumerate(samples)
        if len(b)
    ]
    t = np.concatenate(tg, 0) if tg else np.zeros((0, 6), np.float32)
    return torch.from_numpy(imgs), torch.from_numpy(t)


def lr_at(it: float, total: float, warmup: float, cfg) -> float:
    """Learning-rate factor at iteration ``it``: linear warmup then cosine to ``lr_final_ratio``."""
    if it < warmup:
        return (it + 1) / warmup
    p = min(1.0, (it - warmup) / max(1.0, total - warmup))
    return cfg.lr_final_ratio + (1 - cfg.lr_final_ratio) * 0.5 * (1 + math.cos(math.pi * p))


def make_optimizer(model: nn.Module, cfg) -> torch.optim.Optimizer:
    """AdamW; no weight decay on BatchNorm weights and biases."""
    decay, no_decay = [], []
    for n, p in model.named_parameters():
        (no_decay if p.ndim <= 1 or n.endswith(".bias") else decay).append(p)
    return torch.optim.AdamW(
        [
            {"params": decay, "weight_decay": cfg.weight_decay},
            {"params": no_decay, "weight_decay": 0.0},
        ],
        lr=cfg.lr,
        betas=(0.9, 0.999),
    )


def compact_state(model: nn.Module) -> dict[str, torch.Tensor]:
    """fp16 copy of the floating tensors of a state dict (integers kept)."""
    return {
        k: (v.detach().half() if v.is_floating_point() else v.detach()).clone()
        for k, v in model.state_dict().items()
    }


def save_checkpoint(obj: dict[str, Any], path: str | Path) -> None:
    """``torch.save`` atomically."""
    with atomic_path(path) as tmp:
        torch.save(obj, tmp)
        os.chmod(tmp, 0o644)


def validate(
    model: nn.Module,
    val_images: list[np.ndarray],
    val_gts: list[ImageBoxes],
    cfg: DetectorConfig,
    batch: int = 16,
) -> EvalResult:
    """VOC mAP (and COCO mAP) of ``model`` on cached validation images."""
    model.eval()
    inf = cfg.infer
    pred = Predictor(model, cfg.class_names, cfg.train.img_size, inf.conf, inf.iou_nms, inf.max_det)
    dets = []
    for i in range(0, len(val_images), batch):
        ims = val_images[i : i + batch]
        for im, d in zip(ims, pred(ims), strict=True):
            h, w = im.shape[:2]
            dets.append(
                ImageBoxes(d.boxes / np.array([w, h, w, h], np.float32), d.classes, d.scores)
            )
    return evaluate(val_gts, dets, cfg.class_names, 0.5, coco=True)


@dataclass
class _State:
    """What training changes and checkpoints: weights, optimiser, best epoch, learning curve."""

    model: Detector
    ema: EMA
    opt: torch.optim.Optimizer
    start_epoch: int = 0
    best_map: float = -1.0
    best_epoch: int = -1
    history: list[dict[str, float]] = field(default_factory=list)
    lineage: dict[str, Any] = field(default_factory=dict)


@dataclass
class _Schedule:
    """Optimiser steps per epoch and in all (for the cosine), warmup, and the steps taken."""

    steps_per_epoch: int
    total_steps: int
    warmup: float
    step: int
    done_steps: int = 0


def train(
    cfg: DetectorConfig,
    data: list[str | Path],
    out: str | Path,
    work_dir: str | Path | None = None,
    resume: str | Path | None = None,
    max_steps: int | None = None,
    progress: bool = True,
    on_best: Callable[[Path, dict[str, Any]], None] | None = None,
    time_limit_s: float | None = None,
    init: str | Path | None = None,
) -> TrainResult:
    """Train on the train part of the YOLO folders ``data``, validating on their val part.

    Writes ``work_dir/last.pt`` (full, resumable) every epoch, ``out`` (compact fp16 EMA weights,
    config, class names, metrics) whenever the validation mAP improves, and
    ``work_dir/history.csv`` (the learning curve). ``max_steps`` stops after that many optimiser
    steps (smoke tests). ``resume`` accepts a full or a compact checkpoint. ``init`` starts from
    the (EMA) weights of a checkpoint with a fresh optimiser and schedule (fine-tuning, e.g. at
    another image size or on more data); the parent's learning curve is kept as ``parent``.
    """
    tc = cfg.train
    out = Path(out)
    work = Path(work_dir) if work_dir is not None else out.with_name(out.stem + "_work")
    work.mkdir(parents=True, exist_ok=True)
    torch.set_num_threads(max(1, tc.threads))
    cv2.setNumThreads(1)
    torch.manual_seed(tc.seed)
    nc = len(cfg.class_names)

    if resume is not None and init is not None:
        raise DoorlogError("--resume and --init exclude each other")
    ckpt = _load_compatible(resume, cfg) if resume is not None else None
    parent = _load_compatible(init, cfg) if init is not None else None
    aug, rng, val_images, val_gts = _load_data(cfg, data, nc, ckpt)
    st = _new_state(cfg, nc)
    if ckpt is not None:
        _resume_state(st, ckpt, resume)
    st.lineage = dict(ckpt.get("parent", {})) if ckpt is not None else {}
    if parent is not None:
        st.lineage = _init_state(st, parent, init)

    crit = DetectionLoss(nc, st.model.strides, tc)
    steps_per_epoch = max(1, math.ceil(len(aug) / tc.batch_size))
    sched = _Schedule(
        steps_per_epoch=steps_per_epoch,
        total_steps=tc.epochs * steps_per_epoch,
        warmup=max(50.0, tc.warmup_epochs * steps_per_epoch),
        step=st.start_epoch * steps_per_epoch,
    )
    wall0 = time.time() - (st.history[-1]["wall_s"] if st.history else 0.0)
    epoch = st.start_epoch
    run0 = time.time()
    requested_epochs = tc.epochs
    for epoch in itertools.count(st.start_epoch):
        if epoch >= tc.epochs:
            epoch -= 1
            break
        st.model.train()
        t0 = time.time()
        sums, nb_done = _train_epoch(st, crit, aug, rng, sched, epoch, tc, progress, max_steps)
        train_s = time.time() - t0
        res = validate(st.ema.module, val_images, val_gts, cfg) if val_images else None
        vmap = res.mAP if res else 0.0
        row = _epoch_row(res, vmap, sums, nb_done, sched, epoch, tc, t0, train_s, wall0)
        st.history.append(row)
        _report_epoch(row, vmap, epoch, tc)
        improved = vmap > st.best_map
        if improved:
            st.best_map, st.best_epoch = vmap, epoch + 1
        _save_epoch(st, cfg, row, vmap, improved, epoch, work, out, on_best)
        if max_steps is not None and sched.done_steps >= max_steps:
            break
        if time_limit_s is not None:
            _fit_time_limit(tc, sched, time_limit_s, run0, epoch, st.start_epoch, requested_epochs)
    return TrainResult(st.best_map, st.best_epoch, epoch + 1, st.history)


def _load_data(
    cfg: DetectorConfig, data: list[str | Path], nc: int, ckpt: dict[str, Any] | None
) -> tuple[TrainAugmenter, np.random.Generator, list[np.ndarray], list[ImageBoxes]]:
    """The training augmenter, its random generator and the cached validation images."""
    tc = cfg.train
    train_ds = YoloDataset.load(data, nc, "train", tc.val_fraction)
    val_ds = YoloDataset.load(data, nc, "val", tc.val_fraction)
    for w in train_ds.warnings + val_ds.warnings:
        log.warning(w)
    if len(train_ds) == 0:
        raise DoorlogError(f"no training images in {', '.join(map(str, data))}")
    log.info("train images: %d, val images: %d", len(train_ds), len(val_ds))
    rng = np.random.default_rng(tc.seed + (ckpt["epoch"] if ckpt else 0))
    aug = TrainAugmenter(train_ds, tc.img_size, tc, rng)
    if len(aug) == 0:
        raise DoorlogError("none of the training images could be read")
    val_images, val_gts = [], []
    for s in val_ds.samples:
        try:
            val_images.append(read_image(s.path))
        except DoorlogError as exc:
            log.warning("%s; skipped", exc)
            continue
        val_gts.append(ImageBoxes.from_labels(s.labels))
    return aug, rng, val_images, val_gts


def _new_state(cfg: DetectorConfig, nc: int) -> _State:
    """A freshly initialised model, its EMA and optimiser."""
    tc = cfg.train
    model = Detector(nc, ModelConfig(**vars(cfg.model)))
    ema = EMA(model, tc.ema_decay, tc.ema_tau)
    opt = make_optimizer(model, tc)
    return _State(model, ema, opt)


def _resume_state(st: _State, ckpt: dict[str, Any], resume: str | Path | None) -> None:
    """Continue from ``ckpt`` (full or compact): weights, optimiser, epoch, best, curve."""
    st.model.load_state_dict(float_state(ckpt["model"]))
    st.ema.module.load_state_dict(float_state(ckpt.get("ema") or ckpt["model"]))
    st.ema.updates = int(ckpt.get("updates", 0)) or 10**6
    if "optimizer" in ckpt:
        st.opt.load_state_dict(ckpt["optimizer"])
    st.start_epoch = int(ckpt["epoch"])
    st.best_map = float(ckpt.get("best_map", ckpt.get("metrics", {}).get("val_mAP", -1.0)))
    st.best_epoch = int(ckpt.get("best_epoch", st.start_epoch))
    st.history = [dict(h) for h in ckpt.get("history", [])]
    log.info("resumed from %s at epoch %d (best mAP %.4f)", resume, st.start_epoch, st.best_map)


def _init_state(st: _State, parent: dict[str, Any], init: str | Path | None) -> dict[str, Any]:
    """Start from the (EMA) weights of ``parent``; returns the lineage to record."""
    sd = float_state(parent.get("ema") or parent["model"])
    st.model.load_state_dict(sd)
    st.ema.module.load_state_dict(sd)
    lineage = {
        "file": Path(init).name,
        "epochs": int(parent["epoch"]),
        "img_size": int(parent["config"]["train"]["img_size"]),
        "best_map": float(parent.get("best_map", -1.0)),
        "history": [dict(h) for h in parent.get("history", [])],
    }
    if parent.get("parent"):
        lineage["parent"] = parent["parent"]
    log.info(
        "initialised from %s (%d epochs at %d px, mAP %.4f)",
        init,
        lineage["epochs"],
        lineage["img_size"],
        lineage["best_map"],
    )
    return lineage


def _train_epoch(
    st: _State,
    crit: DetectionLoss,
    aug: TrainAugmenter,
    rng: np.random.Generator,
    sched: _Schedule,
    epoch: int,
    tc: TrainConfig,
    progress: bool,
    max_steps: int | None,
) -> tuple[np.ndarray, int]:
    """One pass over the training images; returns the summed (loss, box, cls) and batches done."""
    model, opt, bs, n = st.model, st.opt, tc.batch_size, len(aug)
    perm = rng.permutation(n)
    use_mosaic = epoch < tc.epochs - tc.close_mosaic
    sums = np.zeros(3)
    it = range(sched.steps_per_epoch)
    bar = None
    if progress:
        from tqdm import tqdm

        bar = tqdm(
            it,
            desc=f"epoch {epoch + 1}/{tc.epochs}",
            file=sys.stderr,
            mininterval=5 if sys.stderr.isatty() else 60,
            leave=True,
        )
        it = bar
    nb_done = 0
    for bi in it:
        idx = perm[bi * bs : (bi + 1) * bs]
        if len(idx) < 2 and n >= 2:  # BatchNorm needs two samples
            idx = np.concatenate((idx, perm[:1]))
        imgs, targets = collate([aug.sample(int(i), use_mosaic) for i in idx])
        f = lr_at(sched.step, sched.total_steps, sched.warmup, tc)
        for g in opt.param_groups:
            g["lr"] = tc.lr * f
        raw = model(imgs)
        loss, parts = crit(raw, targets, (imgs.shape[2], imgs.shape[3]))
        opt.zero_grad(set_to_none=True)
        loss.backward()
        nn.utils.clip_grad_norm_(model.parameters(), 10.0)
        opt.step()
        st.ema.update(model)
        sched.step += 1
        sched.done_steps += 1
        nb_done += 1
        sums += (loss.item() / len(idx), parts["box"], parts["cls"])
        if bar is not None:
            bar.set_postfix(loss=f"{sums[0] / nb_done:.3f}", lr=f"{tc.lr * f:.2e}", refresh=False)
        if max_steps is not None and sched.done_steps >= max_steps:
            break
    if bar is not None:
        bar.close()
    return sums, nb_done


def _epoch_row(
    res: EvalResult | None,
    vmap: float,
    sums: np.ndarray,
    nb_done: int,
    sched: _Schedule,
    epoch: int,
    tc: TrainConfig,
    t0: float,
    train_s: float,
    wall0: float,
) -> dict[str, float]:
    """The learning-curve row of an epoch (losses, lr, validation mAPs and APs, timings)."""
    row = {
        "epoch": epoch + 1,
        "loss": sums[0] / max(nb_done, 1),
        "box": sums[1] / max(nb_done, 1),
        "cls": sums[2] / max(nb_done, 1),
        "lr": tc.lr * lr_at(sched.step, sched.total_steps, sched.warmup, tc),
        "val_mAP": vmap,
        "val_coco_mAP": (res.coco_mAP or 0.0) if res else 0.0,
        "epoch_s": time.time() - t0,
        "wall_s": time.time() - wall0,
        "train_img_s": nb_done * tc.batch_size / max(train_s, 1e-9),
    }
    if res:
        for name, r in res.classes.items():
            row[f"ap_{name}"] = r.ap
    return {k: (int(v) if k == "epoch" else float(v)) for k, v in row.items()}


def _report_epoch(row: dict[str, float], vmap: float, epoch: int, tc: TrainConfig) -> None:
    """Log the epoch, and print it to a non-terminal stderr."""
    aps = " ".join(f"{k[3:]}={v:.3f}" for k, v in row.items() if k.startswith("ap_"))
    log.info(
        "epoch %d/%d loss %.3f val mAP %.4f coco %.4f [%s] %.0fs (%.1f img/s)",
        epoch + 1,
        tc.epochs,
        row["loss"],
        vmap,
        row["val_coco_mAP"],
        aps,
        row["epoch_s"],
        row["train_img_s"],
    )
    if not sys.stderr.isatty():
        print(
            f"epoch {epoch + 1}/{tc.epochs} loss {row['loss']:.3f} val_mAP {vmap:.4f} [{aps}]",
            file=sys.stderr,
            flush=True,
        )


def _save_epoch(
    st: _State,
    cfg: DetectorConfig,
    row: dict[str, float],
    vmap: float,
    improved: bool,
    epoch: int,
    work: Path,
    out: Path,
    on_best: Callable[[Path, dict[str, Any]], None] | None,
) -> None:
    """``work/last.pt`` and ``work/history.csv`` every epoch; ``out`` when the mAP improved."""
    base = {
        "format": CHECKPOINT_FORMAT,
        "version": 1,
        "config": cfg.to_dict(),
        "epoch": epoch + 1,
        "best_map": float(st.best_map),
        "best_epoch": st.best_epoch,
        "history": st.history,
    }
    if st.lineage:
        base["parent"] = st.lineage
    full = dict(
        base,
        kind="full",
        model=st.model.state_dict(),
        ema=st.ema.module.state_dict(),
        optimizer=st.opt.state_dict(),
        updates=st.ema.updates,
    )
    save_checkpoint(full, work / "last.pt")
    write_history(st.history, work / "history.csv")
    if improved:
        metrics = {
            "val_mAP": float(vmap),
            "val_coco_mAP": row["val_coco_mAP"],
            **{k: v for k, v in row.items() if k.startswith("ap_")},
        }
        compact = dict(
            base,
            kind="compact",
            model=compact_state(st.ema.module),
            metrics=metrics,
            updates=st.ema.updates,
        )
        save_checkpoint(compact, out)
        if on_best is not None:
            on_best(out, metrics)


def _fit_time_limit(
    tc: TrainConfig,
    sched: _Schedule,
    time_limit_s: float,
    run0: float,
    epoch: int,
    start_epoch: int,
    requested_epochs: int,
) -> None:
    """Cut ``tc.epochs`` (and the schedule's length) to the epochs that fit the time limit."""
    used = time.time() - run0
    per_epoch = used / (epoch + 1 - start_epoch)
    fit = epoch + 1 + int((time_limit_s - used) / (1.05 * per_epoch))
    new = min(max(fit, epoch + 1), requested_epochs)
    if new != tc.epochs:
        log.info("time limit: %d epochs (%.0f s per epoch so far)", new, per_epoch)
        tc.epochs = new
        sched.total_steps = tc.epochs * sched.steps_per_epoch


def _load_compatible(path: str | Path, cfg: DetectorConfig) -> dict[str, Any]:
    """A checkpoint whose class list and network shape equal ``cfg``'s (else a clear error)."""
    ckpt = load_checkpoint(path)
    names = list(ckpt["config"]["class_names"])
    if names != list(cfg.class_names):
        raise DoorlogError(
            f"checkpoint {path} was trained for classes {names}, not {list(cfg.class_names)}"
        )
    if ckpt["config"]["model"] != dict(vars(cfg.model)):
        raise DoorlogError(f"checkpoint {path} has another model config: {ckpt['config']['model']}")
    return ckpt


def write_history(history: list[dict[str, float]], path: str | Path) -> None:
    """Learning curve CSV (one row per epoch)."""
    keys = list(HISTORY_FIELDS)
    for h in history:
        keys += [k for k in h if k not in keys]
    with atomic_path(path) as tmp, open(tmp, "w", newline="", encoding="utf-8") as f:
        w = csv.DictWriter(f, fieldnames=keys)
        w.writeheader()
        for h in history:
            w.writerow({k: (f"{v:.6g}" if isinstance(v, float) else v) for k, v in h.items()})


def env_threads() -> int:
    """Thread count from ``DOORLOG_THREADS`` (unset: 0 = keep the config)."""
    return int(os.environ.get("DOORLOG_THREADS", "0") or 0)
