"""The stages doorlog pipelines are built from. Each wraps one stage package."""

from __future__ import annotations

import json

from doorlog.config import LogConfig, from_dict
from doorlog.pipeline.registry import LOG, StageContext, stage
from doorlog.util.atomic import atomic_path, write_parquet


def _log_config(ctx: StageContext) -> LogConfig:
    return from_dict(LogConfig, ctx.params.get("log", {}), "ingest.log")


@stage(
    "ingest",
    inputs=(LOG,),
    outputs=("info.json", "frames.parquet"),
    modules=("doorlog.io.frame_table",),
)
def ingest(ctx: StageContext) -> None:
    """Log summary (``info.json``) and the RGB-D frames table (``frames.parquet``)."""
    from doorlog.io import open_log
    from doorlog.io.frame_table import frame_table

    cfg = _log_config(ctx)
    with open_log(ctx.log) as reader:
        summary = reader.summary()
        df = frame_table(reader, cfg)
        ctx.warnings.extend(reader.warnings)  # already logged by the reader
    with atomic_path(ctx.path("info.json")) as tmp:
        tmp.write_text(json.dumps(summary.to_json(), indent=1))
    write_parquet(df, ctx.path("frames.parquet"))
