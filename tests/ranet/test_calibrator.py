"""The grasp calibrator: fitted on attempts, it ranks by what it was fitted on; its file's errors; a plan's records."""

import json

import numpy as np
import pytest

from ranet.calibrator import TWIN_SLIP_CAP_MM, Calibrator, fit_calibrator, plan_records
from ranet.errors import RanetError
from ranet.ranking import rank_auc


def _attempts(n, seed):
    """Attempts whose outcome depends on the judge's logit and on the grid, not on the choosing critic's P."""
    rng = np.random.default_rng(seed)
    rows = []
    for _ in range(n):
        judge, grid = rng.uniform(0.5, 0.999), bool(rng.random() < 0.4)
        z = 2.0 * np.log(judge / (1 - judge)) - 1.5 * grid - 4.0
        rows.append({"quality": rng.uniform(0.9, 0.999), "judge": judge, "grid": grid, "candidates": 50,
                     "convincing": 3, "rank": 0, "runner_up": 0.9, "network_quality": 0.5, "width_m": 0.05,
                     "success": bool(rng.random() < 1 / (1 + np.exp(-z)))})
    return rows


def test_a_fitted_calibrator_ranks_new_attempts_by_the_features_that_decide_them(tmp_path):
    train, test = _attempts(3000, 0), _attempts(2000, 1)
    cal = fit_calibrator(train, ["quality", "judge", "grid"], judge="critic.safetensors")
    w = dict(zip(cal.features, cal.weights, strict=True))
    assert w["judge"] > 0 > w["grid"] and abs(w["quality"]) < 0.3 * w["judge"]
    ok = np.array([r["success"] for r in test])
    auc_cal = rank_auc(cal.logits(test), ok)
    auc_quality = rank_auc(np.array([r["quality"] for r in test]), ok)
    assert auc_cal > 0.75 and abs(auc_quality - 0.5) < 0.06
    path = tmp_path / "calibrator.json"
    path.write_text(json.dumps(cal.to_json()))
    again = Calibrator.load(str(path))
    np.testing.assert_allclose(again.probabilities(test), cal.probabilities(test))
    assert again.judge_path(str(path)) == str(tmp_path / "critic.safetensors")
    with pytest.raises(RanetError, match="both held and failed"):
        fit_calibrator([r for r in train if r["success"]], ["quality"])
    assert "twin" not in cal.to_json() and not cal.needs_twin


def test_a_calibrator_of_the_twin_check_keeps_the_twins_settings():
    rows = [{**r, "twin": 1.0 if r["success"] else 0.5} for r in _attempts(400, 2)]
    cal = fit_calibrator(rows, ["quality", "twin"], twin={"copies": 2}, twin_checked=3)
    assert cal.needs_twin and dict(zip(cal.features, cal.weights, strict=True))["twin"] > 0
    again = Calibrator.from_json(json.loads(json.dumps(cal.to_json())))
    assert again.twin == {"copies": 2} and again.twin_checked == 3
    recs = plan_records([0.99, 0.98, 0.9], None, [False] * 3, [0.5] * 3, [0.05] * 3, twin=[(0.5, 4.0), (1.0, 0.5)])
    assert [r["twin"] for r in recs] == [0.5, 1.0, 0.0]  # the third was not tried
    assert [r["twin_slip_mm"] for r in recs] == [4.0, 0.5, TWIN_SLIP_CAP_MM]  # and slips as a fallen object


def test_a_calibrator_learns_that_a_grasp_whose_object_slides_in_the_twins_pads_holds_less():
    rng = np.random.default_rng(3)
    rows = []
    for r in _attempts(600, 4):  # every twin trial held; the failed grasps' objects slid farther
        rows.append({**r, "twin": 1.0, "twin_slip_mm": float(rng.gamma(2.0, 2.5 if not r["success"] else 0.6))})
    cal = fit_calibrator(rows, ["quality", "twin_slip"], twin={"copies": 6})
    assert cal.needs_twin and cal.to_json()["twin"] == {"copies": 6}
    assert dict(zip(cal.features, cal.weights, strict=True))["twin_slip"] < 0
    ok = np.array([r["success"] for r in rows])
    assert rank_auc(cal.logits(rows), ok) > rank_auc(np.array([r["quality"] for r in rows]), ok) + 0.1
    assert not Calibrator.from_json({**cal.to_json(), "features": ["quality", "judge"], "judge": "j"}).needs_twin


@pytest.mark.parametrize("text, match", [
    ("{", "not a calibrator JSON file"),
    ("[1, 2]", "not an object"),
    ('{"kind": "other"}', "not a grasp calibrator"),
    ('{"kind": "ranet-grasp-calibrator", "features": ["quality"], "mean": [0], "std": [1], "weights": []'
     ', "bias": 0}', "differ in length"),
    ('{"kind": "ranet-grasp-calibrator", "features": ["quality"], "mean": [0], "std": [0], "weights": [1]'
     ', "bias": 0}', "std is not positive"),
    ('{"kind": "ranet-grasp-calibrator", "features": ["colour"], "mean": [0], "std": [1], "weights": [1]'
     ', "bias": 0}', "unknown calibrator feature.*valid: quality"),
    ('{"kind": "ranet-grasp-calibrator", "features": ["judge"], "mean": [0], "std": [1], "weights": [1]'
     ', "bias": 0}', "names no judge critic"),
    ('{"kind": "ranet-grasp-calibrator", "features": ["quality"], "mean": [0], "std": [1], "weights": [1]}',
     "bias"),
    ('{"kind": "ranet-grasp-calibrator", "features": ["twin"], "mean": [0], "std": [1], "weights": [1]'
     ', "bias": 0, "twin_checked": 0}', "'twin_checked' must be a positive integer"),
    ('{"kind": "ranet-grasp-calibrator", "features": ["twin"], "mean": [0], "std": [1], "weights": [1]'
     ', "bias": 0, "twin": [1]}', "'twin' is not an object"),
])
def test_a_bad_calibrator_file_is_one_error_naming_it(tmp_path, text, match):
    path = tmp_path / "c.json"
    path.write_text(text)
    with pytest.raises(RanetError, match=match):
        Calibrator.load(str(path))
    with pytest.raises(RanetError, match="not found"):
        Calibrator.load(str(tmp_path / "nowhere.json"))


def test_a_plans_records_give_each_candidate_its_rank_runner_up_and_the_plans_counts():
    rows = plan_records([0.97, 0.95, 0.95, 0.5], [0.9, 0.8, 0.7, 0.6], [False, True, False, True],
                        [0.6, 0.0, 0.4, 0.0], [0.05, 0.06, 0.07, 0.08])
    assert [r["rank"] for r in rows] == [0, 1, 2, 3]
    assert [r["runner_up"] for r in rows] == [0.95, 0.97, 0.97, 0.97]
    assert {r["candidates"] for r in rows} == {4} and {r["convincing"] for r in rows} == {3}
    assert [r["grid"] for r in rows] == [False, True, False, True]
    assert [r["judge"] for r in rows] == [0.9, 0.8, 0.7, 0.6]
    assert plan_records([0.9], None, [False], [0.3], [0.05])[0]["runner_up"] == 0.0
