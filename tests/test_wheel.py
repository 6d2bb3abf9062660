"""The built wheel is self-contained: installed into a fresh virtual environment, away from the
repository, ``doorlog run --out D`` runs the main job to a full report.

The fresh environment gets doorlog from the wheel only; its third-party dependencies are those
of the test's own environment (a ``.pth`` line adding its site-packages, so the test needs no
network and no minutes of installs). The test checks that ``doorlog`` is imported from the wheel,
not from the repository (an editable install's finder comes after the wheel's copy).
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
import sysconfig
import venv
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]


def _run(cmd: list[str], cwd: Path, timeout: float) -> subprocess.CompletedProcess:
    env = {k: v for k, v in os.environ.items() if k not in ("PYTHONPATH", "VIRTUAL_ENV")}
    return subprocess.run(cmd, cwd=cwd, env=env, capture_output=True, text=True, timeout=timeout)


@pytest.mark.slow
def test_the_wheel_runs_the_main_job(tmp_path):
    dist = tmp_path / "dist"
    build = _run(
        [sys.executable, "-m", "pip", "wheel", "-q", "--no-deps", "--no-build-isolation",
         "-w", str(dist), str(REPO)],
        tmp_path, 300,
    )  # fmt: skip
    assert build.returncode == 0, build.stderr[-2000:]
    (wheel,) = dist.glob("doorlog-*.whl")

    env_dir = tmp_path / "fresh"
    venv.create(env_dir, with_pip=False)
    py = env_dir / "bin" / "python"
    site = Path(
        _run([str(py), "-c", "import sysconfig; print(sysconfig.get_paths()['purelib'])"],
             tmp_path, 60).stdout.strip()
    )  # fmt: skip
    deps = sysconfig.get_paths()["purelib"]
    (site / "_deps.pth").write_text(f"import site; site.addsitedir({deps!r})\n")
    install = _run(
        [sys.executable, "-m", "pip", "--python", str(py), "install", "-q", "--no-deps",
         "--target", str(site), str(wheel)],
        tmp_path, 300,
    )  # fmt: skip
    assert install.returncode == 0, install.stderr[-2000:]

    work = tmp_path / "elsewhere"  # not the repository: nothing of it on the path
    work.mkdir()
    where = _run([str(py), "-c", "import doorlog; print(doorlog.__file__)"], work, 60)
    assert where.returncode == 0, where.stderr[-2000:]
    assert Path(where.stdout.strip()).is_relative_to(site), where.stdout

    out = work / "D"
    run = _run([str(py), "-m", "doorlog", "run", "--out", str(out)], work, 600)
    assert run.returncode == 0, (run.stdout[-2000:], run.stderr[-2000:])
    assert (out / "report.md").is_file() and (out / "recording.rrd").is_file()
    art = json.loads((out / "articulation.json").read_text())
    assert art["model"] in ("prismatic", "revolute")
    # the default session's recording: read back with rerun's reader, at most 40 MB
    from recording_checks import check_recording

    check_recording(out / "recording.rrd", out, out / "session.mcap")
    assert (out / "recording.rrd").stat().st_size <= 40e6
