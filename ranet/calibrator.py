"""The grasp calibrator: P(an executed grasp holds) from what the plan knows about it, not its critic P alone.

The critic that chooses a grasp out of hundreds gives the chosen one a P biased upwards (the winner's curse), the
more so the more candidates it saw and the less it knows the object. The calibrator is a logistic regression, fitted
on the executed attempts of closed-loop rounds of the *seen* families (``docs/calib/run.sh``), over features the
robot has when it plans (:data:`FEATURES`): the choosing critic's logit, the logit of a second critic that did not
choose (a judge), whether the grasp came from ``ranet-dense``'s grid, how many candidates the plan had and how many
convinced the critic, the object under the grasp as the depth image shows it, whether the round's earlier grasps
held, and how often the grasp held when tried on a twin of the depth image and how far its object slid in the
pads there (``twin``, ``twin_slip``). It re-scores the planner's candidates (their order stays the critic's); its P
is what the loop records as the grasp's quality. None is shipped as the default (README, "A calibrator fitted on
the seen families' executed grasps").

No MuJoCo and no torch here: feature dicts in, probabilities out. Stored as JSON (a handful of numbers).
"""

from __future__ import annotations

import json
import math
import os
from collections.abc import Mapping, Sequence
from dataclasses import dataclass

import numpy as np

from ranet.errors import RanetError

DEFAULT_CALIBRATOR = os.path.join(os.path.dirname(os.path.abspath(__file__)), "weights", "calibrator.json")
NO_CALIBRATOR = "none"  # --calibrator none: the critic's own P is the recorded quality
CONVINCING_P = 0.9  # a candidate the critic gives at least this counts as convincing (ranet-dense's DENSE_BELOW)


def logit(p) -> np.ndarray:
    """log(p / (1 - p)), with p clipped to [1e-6, 1 - 1e-6]."""
    p = np.clip(np.asarray(p, dtype=np.float64), 1e-6, 1 - 1e-6)
    return np.log(p / (1 - p))


# name -> the feature from one attempt's record (docs/calib/collect.py's rows; the planner builds the same keys)
FEATURES = {
    "quality": lambda r: logit(r["quality"]),  # the choosing critic's logit
    "judge": lambda r: logit(r["judge"]),  # the judge critic's logit on the same grasp
    "grid": lambda r: float(r["grid"]),
    "log_candidates": lambda r: math.log(max(r["candidates"], 1)),
    "log_convincing": lambda r: math.log1p(r["convincing"]),
    "log_rank": lambda r: math.log1p(max(r["rank"], 0)),
    "runner_up": lambda r: logit(r["runner_up"]),
    "network_quality": lambda r: float(r["network_quality"]),
    "width_m": lambda r: float(r["width_m"]),
    # the object under the grasp, from the depth image (pipelines.picking.planners.geometry)
    "log_volume": lambda r: math.log(max(r["volume_m3"], 1e-7)),
    "offset_jaw_m": lambda r: float(r["offset_jaw_m"]),
    "offset_closing_m": lambda r: float(r["offset_closing_m"]),
    "log_torque": lambda r: math.log(max(r["torque_m4"], 1e-10)),
    "contact_m": lambda r: float(r["contact_m"]),
    # the round so far, which a robot knows too (whether its grasps held): failures before, the last one failed
    "failures_before": lambda r: math.log1p(r["failures_before"]),
    "previous_failed": lambda r: float(r["previous_failed"]),
    # the grasp tried on a twin of the depth image (pipelines.picking.planners.twin): the fraction of its trials
    # that held; 0 for a candidate below the plan's ``twin_checked`` best, which was not tried
    "twin": lambda r: float(r["twin"]),
    # and how far its object slid in the pads over those trials, log(1 + mm) (the cap for an untried candidate)
    "twin_slip": lambda r: math.log1p(float(r["twin_slip_mm"])),
    # how far the descent and the closing fingers pushed its object before it was held, log(1 + mm), and how far it
    # turned in the pads in the lift and hold, log(1 + degrees) (round 18; the caps for an untried candidate)
    "twin_push": lambda r: math.log1p(float(r["twin_push_mm"])),
    "twin_turn": lambda r: math.log1p(float(r["twin_turn_deg"])),
}
TWIN_FEATURES = {"twin": "twin", "twin_slip": "twin_slip_mm", "twin_push": "twin_push_mm",
                 "twin_turn": "twin_turn_deg"}  # the features that need the twin check -> their key
TWIN_SLIP_CAP_MM = 30.0
"""[mm] a twin trial's slip counts at most this (an object that fell out slid its whole way); a check whose trials all
ended before the close (each collided), and a candidate not tried, slip this much."""
TWIN_PUSH_CAP_MM = 30.0  # [mm] and its push, as the slip
TWIN_TURN_CAP_DEG = 90.0  # [deg] and its turn, as the slip


GEOMETRY_KEYS = ("volume_m3", "offset_jaw_m", "offset_closing_m", "torque_m4", "contact_m")
GEOMETRY_FEATURES = ("log_volume", "offset_jaw_m", "offset_closing_m", "log_torque", "contact_m")  # read them


def feature_matrix(rows: Sequence[Mapping], names: Sequence[str]) -> np.ndarray:
    """``rows`` (records with the keys :data:`FEATURES` reads) as an (N, len(names)) float array."""
    unknown = [n for n in names if n not in FEATURES]
    if unknown:
        raise RanetError(f"unknown calibrator feature(s) {', '.join(unknown)}; valid: {', '.join(FEATURES)}")
    try:
        return np.array([[float(FEATURES[n](r)) for n in names] for r in rows], dtype=np.float64).reshape(len(rows),
                                                                                                          len(names))
    except KeyError as exc:
        raise RanetError(f"a calibrator record lacks {exc.args[0]!r}") from None


def fit_logistic(x: np.ndarray, y: np.ndarray, l2: float = 1.0, iters: int = 50) -> tuple[np.ndarray, float]:
    """L2-penalised logistic regression by Newton's method (the bias not penalised): (weights, bias)."""
    n, d = x.shape
    a = np.hstack([x, np.ones((n, 1))])
    w = np.zeros(d + 1)
    pen = np.full(d + 1, l2)
    pen[-1] = 0.0
    for _ in range(iters):
        p = 1 / (1 + np.exp(-(a @ w)))
        g = a.T @ (p - y) + pen * w
        h = (a * (p * (1 - p))[:, None]).T @ a + np.diag(pen) + 1e-9 * np.eye(d + 1)
        step = np.linalg.solve(h, g)
        w -= step
        if np.abs(step).max() < 1e-10:
            break
    return w[:-1], float(w[-1])


@dataclass(frozen=True)
class Calibrator:
    """P = sigmoid(bias + sum_k weights[k] * (feature_k - mean[k]) / std[k]); ``judge``: the second critic's weights
    (a path relative to the calibrator file's folder, or absolute; several joined by commas: an ensemble, its logits
    averaged), needed when ``judge`` is among the features."""

    features: tuple[str, ...]
    mean: tuple[float, ...]
    std: tuple[float, ...]
    weights: tuple[float, ...]
    bias: float
    judge: str | None = None
    twin: Mapping | None = None  # the twin's settings (pipelines.picking.planners.twin.TwinConfig's fields)
    twin_checked: int = 1  # how many of a plan's best candidates are tried on the twin

    def logits(self, rows: Sequence[Mapping]) -> np.ndarray:
        x = feature_matrix(rows, self.features)
        return self.bias + ((x - np.array(self.mean)) / np.array(self.std)) @ np.array(self.weights)

    def probabilities(self, rows: Sequence[Mapping]) -> np.ndarray:
        return 1 / (1 + np.exp(-self.logits(rows)))

    @property
    def needs_geometry(self) -> bool:
        """Whether a feature reads the object under the grasp (:data:`GEOMETRY_KEYS` in the records)."""
        return any(f in GEOMETRY_FEATURES for f in self.features)

    @property
    def needs_twin(self) -> bool:
        """Whether a feature reads the twin check (``twin`` and ``twin_slip_mm`` in the records)."""
        return any(f in TWIN_FEATURES for f in self.features)

    def p(self, row: Mapping) -> float:
        return float(self.probabilities([row])[0])

    def to_json(self) -> dict:
        return {"kind": "ranet-grasp-calibrator", "features": list(self.features), "mean": list(self.mean),
                "std": list(self.std), "weights": list(self.weights), "bias": self.bias, "judge": self.judge,
                **({"twin": dict(self.twin), "twin_checked": self.twin_checked} if self.needs_twin else {})}

    @classmethod
    def from_json(cls, d: Mapping, where: str = "calibrator") -> Calibrator:
        try:
            if d.get("kind") != "ranet-grasp-calibrator":
                raise ValueError("not a grasp calibrator (its 'kind' is not 'ranet-grasp-calibrator')")
            names = tuple(str(n) for n in d["features"])
            vals = [tuple(float(v) for v in d[k]) for k in ("mean", "std", "weights")]
            if any(len(v) != len(names) for v in vals):
                raise ValueError("features, mean, std and weights differ in length")
            if any(not s > 0 for s in vals[1]):
                raise ValueError("a std is not positive")
            twin = d.get("twin")
            if twin is not None and not isinstance(twin, Mapping):
                raise ValueError("'twin' is not an object of the twin's settings")
            checked = d.get("twin_checked", 1)
            if isinstance(checked, bool) or not isinstance(checked, int) or checked < 1:
                raise ValueError(f"'twin_checked' must be a positive integer, got {checked!r}")
            cal = cls(names, *vals, float(d["bias"]), d.get("judge"), None if twin is None else dict(twin), checked)
        except KeyError as exc:
            raise RanetError(f"{where}: not a valid calibrator (it lacks {exc.args[0]!r}; a calibrator has features, "
                             "mean, std, weights and bias)") from None
        except (TypeError, ValueError) as exc:
            raise RanetError(f"{where}: not a valid calibrator ({exc})") from None
        feature_matrix([], names)  # unknown feature names are an error here, not at the first plan
        if "judge" in names and not cal.judge:
            raise RanetError(f"{where}: uses the feature 'judge' but names no judge critic")
        return cal

    @classmethod
    def load(cls, path: str) -> Calibrator:
        try:
            with open(path, encoding="utf-8") as f:
                d = json.load(f)
        except FileNotFoundError:
            raise RanetError(f"calibrator file not found: {path}") from None
        except (OSError, UnicodeDecodeError, json.JSONDecodeError) as exc:
            raise RanetError(f"{path}: not a calibrator JSON file ({exc})") from None
        if not isinstance(d, dict):
            raise RanetError(f"{path}: not a calibrator JSON file (not an object)")
        return cls.from_json(d, path)

    def judge_path(self, calibrator_path: str) -> str | None:
        """The judge critic's path (members of an ensemble joined by commas), each relative to the calibrator's
        folder unless absolute."""
        if not self.judge:
            return None
        base = os.path.dirname(calibrator_path)
        return ",".join(m if os.path.isabs(m) else os.path.join(base, m) for m in self.judge.split(","))


def fit_calibrator(rows: Sequence[Mapping], features: Sequence[str], l2: float = 1.0,
                   judge: str | None = None, twin: Mapping | None = None, twin_checked: int = 1) -> Calibrator:
    """The calibrator of ``features`` fitted on ``rows`` (each with ``success``); ``twin``: the settings of the twin
    that scored the rows' ``twin`` (the planner runs the same)."""
    y = np.array([bool(r["success"]) for r in rows], dtype=np.float64)
    if len(y) == 0 or y.min() == y.max():
        raise RanetError("fitting a calibrator needs both held and failed attempts")
    x = feature_matrix(rows, features)
    mean, std = x.mean(axis=0), x.std(axis=0)
    std[std < 1e-9] = 1.0
    w, b = fit_logistic((x - mean) / std, y, l2)
    return Calibrator(tuple(features), tuple(map(float, mean)), tuple(map(float, std)), tuple(map(float, w)), b, judge,
                      None if twin is None else dict(twin), twin_checked)


def twin_record(check) -> dict:
    """A twin check (``(held, slip_mm[, push_mm, turn_deg])``, as :class:`pipelines.picking.planners.twin.TwinCheck`)
    as the record keys the twin features read: what the planner logs, ``docs/twin/score.py`` writes and
    :func:`plan_records` gives (a pair, as rounds 13-17 stored them, has no push and turn)."""
    out = {"twin": float(check[0]), "twin_slip_mm": float(check[1])}
    if len(check) > 2:
        out.update(twin_push_mm=float(check[2]), twin_turn_deg=float(check[3]))
    return out


def plan_records(qualities: Sequence[float], judge: Sequence[float] | None, grid: Sequence[bool],
                 network_quality: Sequence[float], width_m: Sequence[float],
                 outcomes: Sequence[bool] = (), geometry: Sequence[Mapping] | None = None,
                 twin: Sequence | None = None) -> list[dict]:
    """The calibrator's records of one plan's candidates, in the plan's order (best first by the critic): the
    plan-level features (how many candidates, how many convincing), each one's runner-up (the best P of the
    others) and rank, the round so far (``outcomes``: whether each earlier attempt held) and, with ``geometry``,
    each one's object under it (:data:`GEOMETRY_KEYS`) and, with ``twin`` (each a
    :class:`pipelines.picking.planners.twin.TwinCheck`), its twin check (the first ``len(twin)`` candidates; the
    others were not tried: held 0, slip, push and turn at their caps), as ``docs/calib/collect.py`` records them for
    the executed one."""
    fails, last_failed = sum(not o for o in outcomes), bool(outcomes) and not outcomes[-1]
    untried = (0.0, TWIN_SLIP_CAP_MM, TWIN_PUSH_CAP_MM, TWIN_TURN_CAP_DEG)
    q = np.asarray(qualities, dtype=np.float64)
    n, conv = len(q), int((q >= CONVINCING_P).sum())
    top2 = np.sort(q)[::-1][:2] if n else q
    out = []
    for i in range(n):
        runner = (top2[1] if q[i] >= top2[0] and n > 1 else top2[0]) if n > 1 else 0.0
        out.append({"quality": float(q[i]), "judge": float(judge[i]) if judge is not None else float(q[i]),
                    "grid": bool(grid[i]), "candidates": n, "convincing": conv, "rank": i,
                    "runner_up": float(runner), "network_quality": float(network_quality[i]),
                    "width_m": float(width_m[i]), "failures_before": fails, "previous_failed": last_failed,
                    **({} if geometry is None else {k: float(geometry[i][k]) for k in GEOMETRY_KEYS}),
                    **({} if twin is None else twin_record(twin[i] if i < len(twin) else untried))})
    return out
