"""Measuring networks: the comparison study (train, score by rectangle metric and closed loop, tabulate),
rectangle-metric scoring of a checkpoint, and the benchmarks (detector, IK, the whole suite)."""

from pipelines.study.compare import SCHEDULES, CompareConfig, Schedule, compare, plan_runs
from pipelines.study.detection import DetectConfig, detect, draw, score
from pipelines.study.errors import StudyError
from pipelines.study.report import conclusions, correlations, spread, write_markdown, write_plots
from pipelines.study.variants import PLOT_CLOSED_LOOP, PLOT_LATENCY, RESULTS_JSON, RESULTS_MD, VARIANTS

__all__ = ["PLOT_CLOSED_LOOP", "PLOT_LATENCY", "RESULTS_JSON", "RESULTS_MD", "SCHEDULES", "VARIANTS", "CompareConfig",
           "DetectConfig", "Schedule", "StudyError", "compare", "conclusions", "correlations", "detect", "draw",
           "plan_runs", "score", "spread", "write_markdown", "write_plots"]
