"""``doorlog batch --executor ray --address`` against a Ray cluster started as users start one
(``ray start --head``), not Ray's in-process local mode."""

from __future__ import annotations

import contextlib
import json
import os
import shutil
import signal
import socket
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import logfactory as lf
import pandas as pd
import pytest

from doorlog.pipeline.batch import run_batch

BIN = Path(sys.executable).parent


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


@contextlib.contextmanager
def ray_head(num_cpus: int = 2):
    """A Ray head on 127.0.0.1 in its own process group; yields (address, its temp folder).
    Every process it started is killed afterwards (the group), not other Ray instances."""
    if not (BIN / "ray").exists():
        pytest.skip("the ray command is not installed")
    port = _free_port()
    tmp = Path(tempfile.mkdtemp(prefix="ray", dir="/tmp"))  # short: Ray's socket paths
    cmd = [str(BIN / "ray"), "start", "--head", "--block", f"--port={port}",
           "--node-ip-address=127.0.0.1", f"--num-cpus={num_cpus}", "--include-dashboard=false",
           f"--temp-dir={tmp}", "--disable-usage-stats"]  # fmt: skip
    proc = subprocess.Popen(cmd, start_new_session=True, stdout=subprocess.DEVNULL,
                            stderr=subprocess.DEVNULL)  # fmt: skip
    try:
        deadline = time.monotonic() + 90
        while True:
            try:
                socket.create_connection(("127.0.0.1", port), timeout=1).close()
                break
            except OSError:
                if proc.poll() is not None or time.monotonic() > deadline:
                    pytest.fail("ray start --head did not come up")
                time.sleep(0.3)
        yield f"127.0.0.1:{port}", tmp
    finally:
        for sig, wait_s in ((signal.SIGTERM, 10), (signal.SIGKILL, 10)):
            with contextlib.suppress(ProcessLookupError):
                os.killpg(proc.pid, sig)
            try:
                proc.wait(timeout=wait_s)
                break
            except subprocess.TimeoutExpired:
                continue
        with contextlib.suppress(ProcessLookupError):
            os.killpg(proc.pid, signal.SIGKILL)  # what the head started, even after it exited
        shutil.rmtree(tmp, ignore_errors=True)


@pytest.mark.slow
def test_batch_on_a_running_ray_cluster(tmp_path):
    corpus = tmp_path / "corpus"
    corpus.mkdir()
    lf.write_ros1_bag(corpus / "a.bag")
    lf.write_ros2_bag(corpus / "b")
    (corpus / "empty.bag").write_bytes(b"")
    out = tmp_path / "out"
    with ray_head() as (address, ray_tmp):
        res = subprocess.run(
            [str(BIN / "doorlog"), "batch", str(corpus), "--out", str(out), "--executor", "ray",
             "--address", address, "--workers", "2", "--json"],  # fmt: skip
            capture_output=True, text=True, timeout=300,
        )  # fmt: skip
        # the jobs ran in the cluster's worker processes (their logs are in its session folder)
        workers = list(ray_tmp.glob("session_*/logs/worker-*.out"))
    assert res.returncode == 4, res.stderr  # a log failed: exit code FAILED
    assert "1 of 3 logs failed" in res.stderr
    summary = json.loads(res.stdout)
    assert (summary["logs"], summary["ok"]) == (3, 2)
    assert [Path(f["log"]).name for f in summary["failed"]] == ["empty.bag"]
    assert workers, "no Ray worker ran in the cluster"
    ref = tmp_path / "ref"
    run_batch([corpus], ref, executor="local", workers=1)
    key = ["log_id", "stamp_ns"]
    got = pd.read_parquet(out / "datasets" / "frames").sort_values(key).reset_index(drop=True)
    want = pd.read_parquet(ref / "datasets" / "frames").sort_values(key).reset_index(drop=True)
    pd.testing.assert_frame_equal(got, want)


def test_unreachable_ray_address_is_a_one_line_error(tmp_path, cli):
    lf.write_ros1_bag(tmp_path / "a.bag")
    code, _, err = cli("batch", tmp_path / "a.bag", "--out", tmp_path / "out", "--executor",
                       "ray", "--address", f"127.0.0.1:{_free_port()}")  # fmt: skip
    assert code == 3 and "no Ray cluster at 127.0.0.1:" in err and "Traceback" not in err
    assert not (tmp_path / "out").exists()
