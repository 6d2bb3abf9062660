"""Staged pipelines: stage graphs from ``pipelines/*.yaml``, cached and resumable."""

from doorlog.pipeline.engine import Pipeline, RunResult, load_pipeline, run_pipeline
from doorlog.pipeline.registry import STAGES, StageContext, StageSpec, stage

__all__ = [
    "STAGES",
    "Pipeline",
    "RunResult",
    "StageContext",
    "StageSpec",
    "load_pipeline",
    "run_pipeline",
    "stage",
]
