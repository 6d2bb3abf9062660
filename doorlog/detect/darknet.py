"""The thesis's YOLOv3 (darknet ``.cfg`` + ``.weights``) for users who have its trained weights.

OpenCV's DNN module reads darknet models up to OpenCV 4.x (``cv2.dnn.readNetFromDarknet``); it
is used when present. OpenCV 5 dropped the darknet importer, so this module also builds the same
network in torch from the cfg (convolutional, shortcut, route, upsample, maxpool, yolo layers)
and loads the weights file into it. Both paths give the YOLO layers' decoded boxes.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path

import cv2
import numpy as np
import torch
from torch import nn

from doorlog.detect.infer import Detections, nms
from doorlog.errors import DoorlogError


@dataclass
class Section:
    """One ``[type]`` block of a darknet cfg with its ``key=value`` options."""

    type: str
    options: dict[str, str] = field(default_factory=dict)
    line: int = 0

    def get(self, key: str, default: float | int | str | None = None, cast=int):
        if key not in self.options:
            if default is None:
                raise DoorlogError(f"darknet cfg: [{self.type}] at line {self.line} has no {key}")
            return default
        try:
            return cast(self.options[key])
        except ValueError as exc:
            raise DoorlogError(
                f"darknet cfg: [{self.type}] line {self.line}: bad {key}={self.options[key]!r}"
            ) from exc


def parse_cfg(path: str | Path) -> list[Section]:
    """Sections of a darknet cfg file (comments and blank lines skipped)."""
    try:
        text = Path(path).read_text(encoding="utf-8", errors="replace")
    except OSError as exc:
        raise DoorlogError(f"cannot read darknet cfg {path}: {exc}") from exc
    sections: list[Section] = []
    for n, raw in enumerate(text.splitlines(), 1):
        line = raw.split("#", 1)[0].strip()
        if not line:
            continue
        if line.startswith("["):
            if not line.endswith("]"):
                raise DoorlogError(f"darknet cfg {path}:{n}: bad section header {raw!r}")
            sections.append(Section(line[1:-1].strip(), {}, n))
        elif "=" in line and sections:
            k, v = line.split("=", 1)
            sections[-1].options[k.strip()] = v.strip()
        else:
            raise DoorlogError(f"darknet cfg {path}:{n}: cannot parse {raw!r}")
    if not sections or sections[0].type not in ("net", "network"):
        raise DoorlogError(f"darknet cfg {path}: must start with a [net] section")
    return sections


SUPPORTED = {"convolutional", "shortcut", "route", "upsample", "maxpool", "yolo"}


class DarknetNet(nn.Module):
    """A darknet network in torch; ``forward`` returns ``(N, K, 5 + C)`` rows ``cx cy w h obj cls``
    relative to the input size (the YOLO layers' output, as OpenCV gives it)."""

    def __init__(self, sections: list[Section]) -> None:
        super().__init__()
        net = sections[0]
        self.width = net.get("width", 416)
        self.height = net.get("height", 416)
        self.channels = net.get("channels", 3)
        self.letter_box = bool(net.get("letter_box", 0))
        self.layers = nn.ModuleList()
        self.defs: list[Section] = []
        out_ch: list[int] = []
        c = self.channels
        self.num_classes = None
        for s in sections[1:]:
            if s.type not in SUPPORTED:
                raise DoorlogError(
                    f"darknet cfg: layer type [{s.type}] (line {s.line}) is not supported"
                )
            i = len(self.defs)
            mod: nn.Module = nn.Identity()
            if s.type == "convolutional":
                bn = bool(s.get("batch_normalize", 0))
                filt, size, stride = s.get("filters"), s.get("size", 1), s.get("stride", 1)
                pad = (size - 1) // 2 if s.get("pad", 0) else s.get("padding", 0)
                act = s.get("activation", "linear", str)
                if act not in ("leaky", "linear", "relu", "mish", "swish", "logistic"):
                    raise DoorlogError(
                        f"darknet cfg line {s.line}: activation {act!r} not supported"
                    )
                mod = nn.Sequential()
                mod.add_module("conv", nn.Conv2d(c, filt, size, stride, pad, bias=not bn))
                if bn:
                    mod.add_module("bn", nn.BatchNorm2d(filt, eps=1e-5))
                acts = {
                    "leaky": nn.LeakyReLU(0.1),
                    "relu": nn.ReLU(),
                    "mish": nn.Mish(),
                    "swish": nn.SiLU(),
                    "logistic": nn.Sigmoid(),
                }
                if act in acts:
                    mod.add_module("act", acts[act])
                c = filt
            elif s.type == "maxpool":
                size, stride = s.get("size", 2), s.get("stride", 2)
                mod = nn.Sequential(
                    nn.ZeroPad2d((0, size - 1, 0, size - 1)) if stride == 1 else nn.Identity(),
                    nn.MaxPool2d(size, stride, (size - 1) // 2 if stride != 1 else 0),
                )
            elif s.type == "upsample":
                mod = nn.Upsample(scale_factor=s.get("stride", 2), mode="nearest")
            elif s.type == "route":
                idx = [int(v) for v in s.options.get("layers", "").split(",") if v.strip()]
                idx = [j if j >= 0 else i + j for j in idx]
                if not idx or any(j < 0 or j >= i for j in idx):
                    raise DoorlogError(f"darknet cfg line {s.line}: bad route layers")
                s.options["_idx"] = ",".join(map(str, idx))
                c = sum(out_ch[j] for j in idx)
            elif s.type == "shortcut":
                j = s.get("from")
                j = j if j >= 0 else i + j
                if j < 0 or j >= i or out_ch[j] != c:
                    raise DoorlogError(f"darknet cfg line {s.line}: bad shortcut")
                s.options["_idx"] = str(j)
            elif s.type == "yolo":
                anchors = [float(v) for v in s.options.get("anchors", "").split(",") if v.strip()]
                mask = [int(v) for v in s.options.get("mask", "").split(",") if v.strip()]
                ncls = s.get("classes")
                if self.num_classes not in (None, ncls):
                    raise DoorlogError("darknet cfg: [yolo] layers disagree on classes")
                self.num_classes = ncls
                if c != len(mask) * (ncls + 5):
                    raise DoorlogError(
                        f"darknet cfg line {s.line}: the conv before [yolo] must have {len(mask) * (ncls + 5)} filters, has {c}"
                    )
                a = np.asarray(anchors, np.float32).reshape(-1, 2)[mask]
                self.register_buffer(f"anchors{i}", torch.from_numpy(a), persistent=False)
                s.options["_scale_xy"] = s.options.get("scale_x_y", "1")
            self.layers.append(mod)
            self.defs.append(s)
            out_ch.append(c)
        if self.num_classes is None:
            raise DoorlogError("darknet cfg has no [yolo] layer")

    def load_weights(self, path: str | Path) -> None:
        """Read a darknet ``.weights`` file; its size must match the cfg exactly."""
        try:
            data = Path(path).read_bytes()
        except OSError as exc:
            raise DoorlogError(f"cannot read darknet weights {path}: {exc}") from exc
        if len(data) < 20:
            raise DoorlogError(f"darknet weights {path} is too short")
        major, minor, _ = np.frombuffer(data[:12], np.int32)
        off = 20 if major * 10 + minor >= 2 else 16
        w = np.frombuffer(data[off:], np.float32)
        need = self.num_weights()
        if w.size != need:
            raise DoorlogError(
                f"darknet weights {path} hold {w.size} values, the cfg needs {need} (wrong cfg or file)"
            )
        p = 0

        def take(t: torch.Tensor) -> None:
            nonlocal p
            n = t.numel()
            t.data.copy_(torch.from_numpy(w[p : p + n].copy()).view_as(t))
            p += n

        for mod, s in zip(self.layers, self.defs, strict=True):
            if s.type != "convolutional":
                continue
            conv = mod.conv
            if hasattr(mod, "bn"):
                bn = mod.bn
                for t in (bn.bias, bn.weight, bn.running_mean, bn.running_var):
                    take(t)
            else:
                take(conv.bias)
            take(conv.weight)

    def num_weights(self) -> int:
        """Number of float32 values the weights file must hold."""
        n = 0
        for mod, s in zip(self.layers, self.defs, strict=True):
            if s.type == "convolutional":
                n += mod.conv.weight.numel() + (
                    4 * mod.bn.weight.numel() if hasattr(mod, "bn") else mod.conv.bias.numel()
                )
        return n

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        outs: list[torch.Tensor] = []
        dets = []
        h_in, w_in = x.shape[2], x.shape[3]
        for i, (mod, s) in enumerate(zip(self.layers, self.defs, strict=True)):
            if s.type == "route":
                x = torch.cat([outs[int(j)] for j in s.options["_idx"].split(",")], 1)
            elif s.type == "shortcut":
                x = x + outs[int(s.options["_idx"])]
            elif s.type == "yolo":
                dets.append(
                    self._decode(
                        x, getattr(self, f"anchors{i}"), float(s.options["_scale_xy"]), h_in, w_in
                    )
                )
            else:
                x = mod(x)
            outs.append(x)
        return torch.cat(dets, 1)

    def _decode(
        self, x: torch.Tensor, anchors: torch.Tensor, sxy: float, h_in: int, w_in: int
    ) -> torch.Tensor:
        n, _, h, w = x.shape
        na, nc = anchors.shape[0], self.num_classes
        p = x.view(n, na, nc + 5, h, w).permute(0, 3, 4, 1, 2)  # rows (y, x, anchor) as OpenCV
        gy, gx = torch.meshgrid(torch.arange(h), torch.arange(w), indexing="ij")
        xy = p[..., :2].sigmoid() * sxy - 0.5 * (sxy - 1)
        cx = (xy[..., 0] + gx[:, :, None]) / w
        cy = (xy[..., 1] + gy[:, :, None]) / h
        bw = p[..., 2].exp() * anchors[:, 0].view(1, 1, 1, na) / self.width
        bh = p[..., 3].exp() * anchors[:, 1].view(1, 1, 1, na) / self.height
        out = torch.stack((cx, cy, bw, bh), -1)
        return torch.cat((out, p[..., 4:].sigmoid()), -1).reshape(n, -1, nc + 5)


class DarknetDetector:
    """Callable on BGR images -> :class:`Detections`, through OpenCV DNN when it reads darknet
    models, else through :class:`DarknetNet` in torch. Scores are objectness x class probability."""

    def __init__(
        self,
        cfg: str | Path,
        weights: str | Path,
        conf: float = 0.001,
        iou: float = 0.6,
        max_det: int = 300,
        size: int | None = None,
        backend: str = "auto",
    ) -> None:
        sections = parse_cfg(cfg)
        self.net_t = DarknetNet(sections).eval()
        if size is not None:
            if size % 32:
                raise DoorlogError("darknet input size must be a multiple of 32")
            self.net_t.width = self.net_t.height = size
        self.size = (self.net_t.width, self.net_t.height)
        self.num_classes = self.net_t.num_classes
        self.conf, self.iou, self.max_det = conf, iou, max_det
        self.cv_net = None
        use_cv = backend in ("auto", "opencv") and hasattr(cv2.dnn, "readNetFromDarknet")
        if backend == "opencv" and not use_cv:
            raise DoorlogError(
                "this OpenCV has no darknet importer (removed in OpenCV 5); use backend torch"
            )
        if use_cv:
            self.net_t.num_weights()  # validates the cfg
            if Path(weights).stat().st_size < 20:
                raise DoorlogError(f"darknet weights {weights} is too short")
            self.cv_net = cv2.dnn.readNetFromDarknet(str(cfg), str(weights))
        else:
            self.net_t.load_weights(weights)
        self.backend = "opencv" if self.cv_net is not None else "torch"

    def raw(self, images: list[np.ndarray]) -> np.ndarray:
        w, h = self.size
        blob = cv2.dnn.blobFromImages(images, 1 / 255.0, (w, h), swapRB=True, crop=False)
        if self.cv_net is not None:
            self.cv_net.setInput(blob)
            outs = self.cv_net.forward(self.cv_net.getUnconnectedOutLayersNames())
            n = len(images)
            return np.concatenate([o.reshape(n, -1, o.shape[-1]) for o in outs], 1)
        with torch.inference_mode():
            return self.net_t(torch.from_numpy(blob)).numpy()

    def __call__(self, images: list[np.ndarray]) -> list[Detections]:
        if not images:
            return []
        raw = self.raw(images)
        res = []
        for im, r in zip(images, raw, strict=True):
            ih, iw = im.shape[:2]
            # OpenCV's region layer already multiplies the class scores by the objectness
            scores = r[:, 5:] if self.cv_net is not None else r[:, 4:5] * r[:, 5:]
            a, c = np.nonzero(scores > self.conf)
            s = scores[a, c]
            b = r[a, :4]
            boxes = np.stack(
                (
                    (b[:, 0] - b[:, 2] / 2) * iw,
                    (b[:, 1] - b[:, 3] / 2) * ih,
                    (b[:, 0] + b[:, 2] / 2) * iw,
                    (b[:, 1] + b[:, 3] / 2) * ih,
                ),
                1,
            ).astype(np.float32)
            boxes[:, [0, 2]] = boxes[:, [0, 2]].clip(0, iw)
            boxes[:, [1, 3]] = boxes[:, [1, 3]].clip(0, ih)
            keep = nms(boxes, s, c, self.iou, self.max_det)
            res.append(
                Detections(boxes[keep], s[keep].astype(np.float32), c[keep].astype(np.int64))
            )
        return res


def save_weights(net: DarknetNet, path: str | Path) -> None:
    """Write ``net``'s parameters as a darknet ``.weights`` file (version 0.2, darknet order)."""
    parts = [np.array([0, 2, 0], np.int32).tobytes(), np.array([0], np.int64).tobytes()]
    for mod, s in zip(net.layers, net.defs, strict=True):
        if s.type != "convolutional":
            continue
        ts = (
            [mod.bn.bias, mod.bn.weight, mod.bn.running_mean, mod.bn.running_var]
            if hasattr(mod, "bn")
            else [mod.conv.bias]
        )
        for t in [*ts, mod.conv.weight]:
            parts.append(t.detach().numpy().astype(np.float32).ravel().tobytes())
    Path(path).write_bytes(b"".join(parts))


def write_random_weights(net: DarknetNet, path: str | Path, seed: int = 0) -> None:
    """A weights file of the right shape with random, well-scaled values (tests, benchmarks)."""
    g = torch.Generator().manual_seed(seed)
    with torch.no_grad():
        for mod, s in zip(net.layers, net.defs, strict=True):
            if s.type != "convolutional":
                continue
            w = mod.conv.weight
            w.copy_(torch.randn(w.shape, generator=g) / math.sqrt(w[0].numel()))
            if hasattr(mod, "bn"):
                n = w.shape[0]
                mod.bn.weight.copy_(1 + 0.1 * torch.randn(n, generator=g))
                mod.bn.bias.copy_(0.1 * torch.randn(n, generator=g))
                mod.bn.running_mean.copy_(0.1 * torch.randn(n, generator=g))
                mod.bn.running_var.copy_(1 + torch.rand(n, generator=g))
            else:
                mod.conv.bias.copy_(0.1 * torch.randn(w.shape[0], generator=g))
    save_weights(net, path)
