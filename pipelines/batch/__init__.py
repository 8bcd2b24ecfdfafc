"""Batch evaluation: the runner (local processes or Ray), the crash-safe episode file, statistics (Wilson 95 %
intervals, seed blocks) and plots.

    from pipelines.batch import EvaluateConfig, evaluate
    from pipelines.picking import RoundConfig
    summary = evaluate(EvaluateConfig(out="runs/x", round=RoundConfig(scene="single", planner="oracle"), rounds=20))
"""

from pipelines.batch.episodes import EPISODES_FILE, read_episodes, select_episodes
from pipelines.batch.errors import BatchError
from pipelines.batch.evaluation import LOG_DIR, PLOT_FILE, SUMMARY_FILE, EvaluateConfig, evaluate
from pipelines.batch.plots import plot_success
from pipelines.batch.runner import BACKENDS, MAX_TRIES, error_entry
from pipelines.batch.stats import (
    WALL_TIME_KEYS,
    attempt_shapes,
    block_figures,
    mean_std,
    success_tables,
    summarize,
    wilson_interval,
)

__all__ = ["BACKENDS", "EPISODES_FILE", "LOG_DIR", "MAX_TRIES", "PLOT_FILE", "SUMMARY_FILE", "WALL_TIME_KEYS",
           "BatchError", "EvaluateConfig", "attempt_shapes", "block_figures", "error_entry", "evaluate", "mean_std",
           "plot_success", "read_episodes", "select_episodes", "success_tables", "summarize", "wilson_interval"]
