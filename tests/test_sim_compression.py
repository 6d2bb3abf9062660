"""The simulator's chunk compression (``--compression``): the same messages in every codec, the
codec the file says, and a clear error for an unknown one; the detector's ONNX check imports
nothing."""

from __future__ import annotations

import hashlib
import subprocess
import sys
from pathlib import Path

import pytest
from mcap.reader import make_reader

from doorlog.errors import ConfigError
from doorlog.io import open_log
from doorlog.sim.simulate import SimOptions, simulate


def _messages(path: Path) -> tuple[str, int, set[str]]:
    """(digest of every message's topic, log time and bytes in log-time order, count, the
    chunks' compressions) read with the plain mcap reader."""
    h, n = hashlib.sha256(), 0
    with path.open("rb") as f:
        reader = make_reader(f)
        codecs = {c.compression for c in reader.get_summary().chunk_indexes}
        for _, channel, m in reader.iter_messages(log_time_order=True):
            h.update(channel.topic.encode())
            h.update(m.log_time.to_bytes(8, "little"))
            h.update(m.data)
            n += 1
    return h.hexdigest(), n, codecs


def test_every_compression_writes_the_same_messages(tmp_path):
    logs = {}
    for codec in ("lz4", "zstd", "none"):
        out = tmp_path / f"{codec}.mcap"
        opts = SimOptions("drawer", seed=3, duration=2.0, fps=2.0, width=96, height=72,
                          compression=codec)  # fmt: skip
        simulate(opts, None, out)
        logs[codec] = _messages(out)
        with open_log(out) as r:
            assert r.summary().compression == codec
    assert logs["lz4"][2] == {"lz4"} and logs["zstd"][2] == {"zstd"} and logs["none"][2] == {""}
    assert logs["lz4"][1] > 50
    assert logs["lz4"][:2] == logs["zstd"][:2] == logs["none"][:2]
    assert SimOptions("drawer").compression == "lz4"  # the default


def test_unknown_compression_is_a_config_error(tmp_path):
    with pytest.raises(ConfigError, match="unknown compression 'brotli'"):
        simulate(
            SimOptions("drawer", duration=1.0, compression="brotli"), None, tmp_path / "x.mcap"
        )
    assert not list(tmp_path.iterdir())


def test_simulate_cli_rejects_an_unknown_compression(tmp_path):
    res = subprocess.run(
        [
            sys.executable,
            "-m",
            "doorlog",
            "simulate",
            "-s",
            "drawer",
            "--compression",
            "brotli",
            "--out",
            str(tmp_path / "x.mcap"),
        ],  # fmt: skip
        capture_output=True,
        text=True,
    )
    assert res.returncode == 3
    assert res.stderr.strip().splitlines() == [
        "doorlog: error: unknown compression 'brotli' (choose from lz4, zstd, none)"
    ]


def test_onnx_check_imports_neither_onnx_nor_onnxruntime():
    code = (
        "import sys; from doorlog.detect.export import onnx_available; ok = onnx_available(); "
        "print(ok, 'onnx' in sys.modules, 'onnxruntime' in sys.modules)"
    )
    res = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert res.stdout.split() == ["True", "False", "False"]
