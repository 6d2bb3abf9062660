from __future__ import annotations

import logging
import sys
from pathlib import Path

import pytest

sys.path.insert(0, str(Path(__file__).resolve().parent))

REPO = Path(__file__).resolve().parents[1]
SHARED = REPO.parent / "shared"


@pytest.fixture
def cli(capsys, monkeypatch):
    """Run the doorlog CLI in-process through its real entry point; returns (code, stdout, stderr)."""
    from doorlog.cli.main import main

    def run(*args: str) -> tuple[int, str, str]:
        monkeypatch.setattr(sys, "argv", ["doorlog", *map(str, args)])
        code = 0
        try:
            main()
        except SystemExit as exc:
            code = exc.code if isinstance(exc.code, int) else (0 if exc.code is None else 1)
        finally:
            # the CLI configures logging on the captured stderr; do not leak it into later tests
            logging.getLogger().handlers.clear()
        out, err = capsys.readouterr()
        return code, out, err

    return run


@pytest.fixture
def shared() -> Path:
    if not SHARED.is_dir():
        pytest.skip(f"{SHARED} not present (shared data lives beside the repository)")
    return SHARED


@pytest.fixture(scope="session")
def sim_log(tmp_path_factory):
    """``sim_log(scenario, seed=1, **opts)``: a small simulated session, made once per test run."""
    cache: dict = {}
    root = tmp_path_factory.mktemp("simlogs")

    def make(scenario: str, seed: int = 1, duration: float = 12.0, fps: float = 2.0, width: int = 160,
             height: int = 120, **kw) -> Path:  # fmt: skip
        from doorlog.sim.simulate import SimOptions, simulate

        key = (scenario, seed, duration, fps, width, height, tuple(sorted(kw.items())))
        if key not in cache:
            path = root / f"{scenario}-{seed}-{len(cache)}.mcap"
            simulate(
                SimOptions(
                    scenario,
                    seed=seed,
                    duration=duration,
                    fps=fps,
                    width=width,
                    height=height,
                    **kw,
                ),
                out=path,
            )
            cache[key] = path
        return cache[key]

    return make
