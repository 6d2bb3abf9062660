"""Where doorlog's own data lives: ``configs/`` and ``pipelines/`` as package data.

In a source checkout ``doorlog/configs`` and ``doorlog/pipelines`` are links to the repository's
top-level folders; a built wheel carries copies, so an installed doorlog finds its defaults
without the repository. Both are located through :mod:`importlib.resources`.
"""

from __future__ import annotations

from importlib.resources import files
from pathlib import Path


def _package_dir(name: str) -> Path:
    return Path(str(files("doorlog").joinpath(name)))


def configs_dir() -> Path:
    """The folder of the default configuration files (``configs/*.yaml``)."""
    return _package_dir("configs")


def pipelines_dir() -> Path:
    """The folder of the named pipelines (``pipelines/*.yaml``)."""
    return _package_dir("pipelines")
