"""ONNX export of a detector checkpoint and ONNX inference (onnxruntime, else OpenCV DNN)."""

from __future__ import annotations

import json
import os
import warnings
from pathlib import Path

import numpy as np

from doorlog.detect.infer import Predictor, load_checkpoint, model_from_checkpoint
from doorlog.errors import DoorlogError
from doorlog.util.atomic import atomic_path


def export_onnx(
    weights: str | Path, out: str | Path, img_size: int | None = None, opset: int = 17
) -> Path:
    """Write ``out`` (ONNX, dynamic batch, input ``images (N, 3, S, S)`` RGB in [0, 1], output
    ``raw (N, A, 4 + C)``); class names, image size and strides go in the metadata."""
    try:
        import onnx
    except ImportError as exc:
        raise DoorlogError("ONNX export needs the 'onnx' package (pip install onnx)") from exc
    import torch

    ckpt = load_checkpoint(weights)
    model, cfg = model_from_checkpoint(ckpt)
    size = img_size or cfg.infer.img_size
    x = torch.zeros(1, 3, size, size)
    out = Path(out)
    with atomic_path(out) as tmp, warnings.catch_warnings():
        warnings.simplefilter("ignore")
        torch.onnx.export(
            model,
            (x,),
            str(tmp),
            dynamo=False,
            opset_version=opset,
            input_names=["images"],
            output_names=["raw"],
            dynamic_axes={"images": {0: "batch"}, "raw": {0: "batch"}},
        )
        m = onnx.load(str(tmp))
        meta = {
            "class_names": json.dumps(cfg.class_names),
            "img_size": str(size),
            "strides": json.dumps(model.strides),
            "format": "doorlog-detector-onnx",
            "infer": json.dumps(cfg.to_dict()["infer"]),
        }
        for k, v in meta.items():
            p = m.metadata_props.add()
            p.key, p.value = k, v
        onnx.save(m, str(tmp))
    return out


class OnnxBackend:
    """Runs an exported model: ``backend(batch) -> raw``; onnxruntime if installed, else OpenCV."""

    def __init__(self, path: str | Path, engine: str = "auto", threads: int | None = None) -> None:
        path = Path(path)
        if not path.is_file():
            raise DoorlogError(f"ONNX model {path} does not exist")
        self.meta: dict[str, str] = {}
        self.engine = engine
        if engine in ("auto", "onnxruntime"):
            try:
                import onnxruntime as ort
            except ImportError:
                if engine == "onnxruntime":
                    raise DoorlogError("onnxruntime is not installed") from None
                engine = "opencv"
            else:
                so = ort.SessionOptions()
                if threads is None:
                    threads = onnx_threads()
                so.intra_op_num_threads = threads  # 0: all cores
                so.inter_op_num_threads = 1
                if not onnx_spinning():  # idle threads sleep instead of burning a core
                    so.add_session_config_entry("session.intra_op.allow_spinning", "0")
                try:
                    self.sess = ort.InferenceSession(
                        str(path), so, providers=["CPUExecutionProvider"]
                    )
                except Exception as exc:  # noqa: BLE001 - any load failure is a bad file
                    raise DoorlogError(f"cannot load ONNX model {path}: {exc}") from exc
                self.meta = dict(self.sess.get_modelmeta().custom_metadata_map)
                self.engine = "onnxruntime"
        if engine == "opencv":
            import cv2

            try:
                self.net = cv2.dnn.readNetFromONNX(str(path))
            except cv2.error as exc:
                raise DoorlogError(f"OpenCV cannot load ONNX model {path}: {exc}") from exc
            self.engine = "opencv"
            try:
                import onnx

                self.meta = {
                    p.key: p.value
                    for p in onnx.load(str(path), load_external_data=False).metadata_props
                }
            except ImportError:
                self.meta = {}
        if self.meta.get("format") != "doorlog-detector-onnx":
            raise DoorlogError(f"{path} is not an ONNX model exported by doorlog export")

    def __call__(self, batch: np.ndarray) -> np.ndarray:
        if self.engine == "onnxruntime":
            return self.sess.run(["raw"], {"images": batch})[0]
        self.net.setInput(batch)
        return np.asarray(self.net.forward())

    def predictor(
        self,
        img_size: int | None = None,
        conf: float | None = None,
        iou: float | None = None,
        max_det: int | None = None,
    ) -> Predictor:
        """A :class:`Predictor` that runs this model."""
        names = json.loads(self.meta["class_names"])
        inf = json.loads(self.meta.get("infer", "{}"))
        size = int(self.meta["img_size"])
        if img_size not in (None, size):
            raise DoorlogError(f"this ONNX model was exported for image size {size}")
        p = Predictor(
            None,
            names,
            size,
            inf.get("conf", 0.001) if conf is None else conf,
            inf.get("iou_nms", 0.6) if iou is None else iou,
            inf.get("max_det", 300) if max_det is None else max_det,
            backend=self,
        )
        p.strides = json.loads(self.meta["strides"])
        return p


def onnx_threads() -> int:
    """onnxruntime's intra-op threads: ``DOORLOG_ONNX_THREADS`` (0: onnxruntime's choice), else
    ``OMP_NUM_THREADS`` (a batch sets 1 per worker), else every core; the outputs do not depend
    on it."""
    for var in ("DOORLOG_ONNX_THREADS", "OMP_NUM_THREADS"):
        v = os.environ.get(var, "").strip()
        if v.isdigit():
            return int(v)
    return os.cpu_count() or 1


def onnx_spinning() -> bool:
    """Whether onnxruntime's idle intra-op threads spin (``DOORLOG_ONNX_SPIN=1``) instead of
    sleeping (the default). Spinning buys little latency and takes a core from whatever runs
    beside the detector (the grasp stage, other workers); the outputs do not depend on it."""
    return os.environ.get("DOORLOG_ONNX_SPIN", "").strip() == "1"


def onnx_available() -> bool:
    """True when both ``onnx`` (export) and ``onnxruntime`` (inference) are installed; looked up,
    not imported (``import onnx`` alone takes about 0.7 s)."""
    from importlib.util import find_spec

    return all(find_spec(m) is not None for m in ("onnx", "onnxruntime"))


def cached_onnx(weights: str | Path, img_size: int | None = None) -> Path:
    """The checkpoint exported to ONNX in the user cache (``$XDG_CACHE_HOME/doorlog``), keyed by
    the checkpoint's content hash and image size; exported on first use."""
    import hashlib

    data = Path(weights).read_bytes()
    key = hashlib.sha1(data).hexdigest()[:16]
    root = Path(os.environ.get("XDG_CACHE_HOME") or Path.home() / ".cache") / "doorlog"
    path = root / f"detector-{key}-{img_size or 'default'}.onnx"
    if not path.is_file():
        export_onnx(weights, path, img_size)
    return path


def predictor_for(
    weights: str | Path | None,
    engine: str = "auto",
    img_size: int | None = None,
    conf: float | None = None,
    iou: float | None = None,
    max_det: int | None = None,
) -> Predictor:
    """A predictor for a ``.pt`` checkpoint (default: the shipped model) or an ``.onnx`` file.

    ``engine``: ``torch``, ``onnxruntime``, ``opencv`` (OpenCV DNN on the ONNX export) or
    ``auto`` (onnxruntime when installed, it is several times faster on CPU; else torch).
    """
    from doorlog.detect.infer import default_weights

    if engine not in ("auto", "torch", "onnxruntime", "opencv"):
        raise DoorlogError(f"unknown engine {engine!r} (auto, torch, onnxruntime, opencv)")
    w = Path(weights) if weights is not None else default_weights()
    if w.suffix.lower() == ".onnx":
        if engine == "torch":
            raise DoorlogError("an .onnx model runs with engine onnxruntime or opencv, not torch")
        return OnnxBackend(w, "auto" if engine == "auto" else engine).predictor(
            img_size, conf, iou, max_det
        )
    if engine == "torch" or (engine == "auto" and not onnx_available()):
        return Predictor.from_weights(w, img_size, conf, iou, max_det)
    try:  # exported (which validates the checkpoint) on first use; torch is not needed after
        path = cached_onnx(w, img_size)
    except OSError:
        import tempfile

        path = export_onnx(w, Path(tempfile.mkdtemp()) / "model.onnx", img_size)
    return OnnxBackend(path, "auto" if engine == "auto" else engine).predictor(
        img_size, conf, iou, max_det
    )
