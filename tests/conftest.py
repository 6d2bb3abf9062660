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
