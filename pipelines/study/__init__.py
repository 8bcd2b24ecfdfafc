"""Measuring networks: the comparison study (train, score by rectangle metric and closed loop, tabulate),
rectangle-metric scoring of a checkpoint, and the benchmarks (detector, IK, the whole suite)."""

from pipelines.study.compare import SCHEDULES, ClosedLoop, CompareConfig, Schedule, compare, plan_runs
from pipelines.study.detection import DetectConfig, detect, draw, score
from pipelines.study.errors import StudyError
from pipelines.study.report import conclusions, correlations, metrics_of, spread, write_markdown, write_plots
from pipelines.study.variants import (
    PLOT_CLOSED_LOOP,
    PLOT_LATENCY,
    RESULTS_JSON,
    RESULTS_MD,
    SHIPPED,
    TRAINING_CURVES,
    VARIANTS,
)

__all__ = ["PLOT_CLOSED_LOOP", "PLOT_LATENCY", "RESULTS_JSON", "RESULTS_MD", "SCHEDULES", "SHIPPED", "TRAINING_CURVES",
           "VARIANTS", "ClosedLoop", "CompareConfig",
           "DetectConfig", "Schedule", "StudyError", "compare", "conclusions", "correlations", "detect", "draw",
           "metrics_of", "plan_runs", "score", "spread", "write_markdown", "write_plots"]
