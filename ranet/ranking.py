"""How well a score ranks outcomes: the AUC (Mann-Whitney U) of a score for successes vs failures.

One function for every place that asks it: the validation of a training run (the predicted quality at the
centres of trialled grasps that held vs failed) and the calibration of executed attempts in the closed loop.
"""

from __future__ import annotations

import numpy as np
from scipy.stats import rankdata


def rank_auc(score, success) -> float | None:
    """P(score of a success > score of a failure), ties count one half (0.5: no ranking, 1: perfect);
    None without both outcomes."""
    score, success = np.asarray(score, float).ravel(), np.asarray(success, bool).ravel()
    n_pos = int(success.sum())
    n_neg = len(success) - n_pos
    if n_pos == 0 or n_neg == 0:
        return None
    ranks = rankdata(score)  # average ranks over ties
    u = ranks[success].sum() - n_pos * (n_pos + 1) / 2
    return float(u / (n_pos * n_neg))
