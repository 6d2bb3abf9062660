"""The detect and grasp stages side by side: the grasp stage works on each frame as soon as the
detector has boxed it, instead of after the whole log.

Both are the log's heaviest stages and need different resources: the detector runs in
onnxruntime (which releases the GIL), the grasp stage in Python and numpy. So while the detect
stage runs in a thread, the grasp stage runs in the engine's thread on a
:class:`~doorlog.geometry.detections.LiveDetections` stream of its boxes, into a staging folder.
Nothing changes in the stage contract: the detect stage's outputs and record are written as
always; the grasp stage's key is computed afterwards from the finished ``detections.parquet``,
and its staged outputs are adopted only when that stage has to run, it succeeded, and every box
lookup it made is what the finished table gives (:meth:`LiveDetections.agrees`). Otherwise the
staged results are dropped and the grasp stage runs as it would have alone, so its tables are
the same either way.
"""

from __future__ import annotations

import logging
import os
import shutil
import threading
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from doorlog.pipeline.registry import StageContext, StageSpec

log = logging.getLogger(__name__)

ENABLED = True  # tests compare against the stages run one after the other
# DOORLOG_SIDE_BY_SIDE=0 in the environment runs them one after the other too
PAIRS = {"detect": "grasp"}  # the stage that streams -> the stage beside it
STREAMED_INPUT = "detections.parquet"

Execute = Callable[[StageSpec, StageContext], tuple[bool, float, str]]


@dataclass
class Staged:
    """The outcome of a stage that ran beside another, waiting to be adopted or dropped."""

    spec: StageSpec
    ctx: StageContext
    ok: bool
    seconds: float

    @property
    def folder(self) -> Path:
        return self.ctx.out

    def drop(self) -> None:
        shutil.rmtree(self.folder, ignore_errors=True)

    def adopt(self, out: Path) -> bool:
        """Move the staged outputs into ``out`` if they are the stage's results on the finished
        stream (True); drop them either way."""
        from doorlog.geometry.detections import load_detections

        try:
            if not self.ok or not all((self.folder / o).exists() for o in self.spec.outputs):
                return False
            if not self.ctx.live.agrees(load_detections(out / STREAMED_INPUT)):
                log.info("%s: box lookups differ from the finished table: rerun", self.spec.name)
                return False
            for o in self.spec.outputs:
                os.replace(self.folder / o, out / o)
            return True
        except Exception:  # noqa: BLE001 - any doubt: the stage runs again on its own
            log.debug("adopting %s failed", self.spec.name, exc_info=True)
            return False
        finally:
            self.drop()


def partner(stages: list[Any], i: int, unavailable: set[str]) -> Any | None:
    """The pipeline stage to run beside ``stages[i]``, or None."""
    ps = stages[i]
    name = PAIRS.get(ps.spec.name)
    off = not ENABLED or os.environ.get("DOORLOG_SIDE_BY_SIDE", "1") == "0"
    if off or name is None or i + 1 >= len(stages) or getattr(ps.params, "stride", 1) != 1:
        return None
    nxt = stages[i + 1]
    if nxt.spec.name != name or getattr(nxt.params, "boxes", "") != "detections":
        return None
    needs = set(nxt.spec.inputs) - {STREAMED_INPUT}
    return None if needs & (unavailable | set(ps.spec.outputs)) else nxt


def side_by_side(
    first: StageSpec, ctx: StageContext, second: Any, state: Path, execute: Execute
) -> tuple[tuple[bool, float, str], Staged]:
    """Run ``first`` (with ``ctx``) in a thread and ``second`` (a pipeline stage) here on its
    live stream, into ``state/staging-<name>``; ``first``'s outcome and ``second``'s staging."""
    from doorlog.geometry.detections import LiveDetections

    live = LiveDetections()
    ctx.live = live
    folder = state / f"staging-{second.spec.name}"
    shutil.rmtree(folder, ignore_errors=True)
    folder.mkdir(parents=True)
    sctx = StageContext(ctx.log, folder, second.params, ctx.log_config, live=live)
    box: dict[str, tuple[bool, float, str]] = {}

    def run_first() -> None:
        try:
            box["res"] = execute(first, ctx)
        finally:
            live.close(ok=box.get("res", (False,))[0])

    th = threading.Thread(target=run_first, name=f"doorlog-{first.name}", daemon=True)
    th.start()
    # an interrupt (Ctrl-C) leaves at once: the thread is a daemon, its writes are atomic
    ok, dt, _ = execute(second.spec, sctx)
    th.join()
    res = box.get("res", (False, 0.0, f"internal error: stage {first.name} did not finish"))
    return res, Staged(second.spec, sctx, ok, dt)


def clean_staging(state: Path) -> None:
    """Remove staging folders a killed run left."""
    for d in state.glob("staging-*"):
        shutil.rmtree(d, ignore_errors=True)
