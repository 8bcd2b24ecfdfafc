"""The trial physics: ``fast`` (sleeping islands, early verdicts) labels as ``exact`` does, for fewer steps."""

import numpy as np
import pytest

from pipelines.bench_trials import BenchTrialsConfig, bench_trials, main
from pipelines.dataset import DatasetConfig, DatasetError
from pipelines.picking.protocol import Failure
from pipelines.picking.trials import GraspTrials, build_trial_scene, render_observation, sample_candidates


@pytest.fixture(scope="module")
def pile():
    rng = np.random.default_rng([7, 3])
    scene = build_trial_scene(rng, 4, scene="pile", families="seen")
    cands = sample_candidates(render_observation(scene), scene, rng, n_centres=2, n_angles=3)
    return scene, cands


def _verdicts(scene, cands, physics):
    trials = GraspTrials(scene, physics=physics)
    out = [trials.trial(c.position, c.yaw, c.opening_m, c.body) for c in cands]
    trials.reset()
    return out, trials.steps


def test_fast_physics_gives_exacts_verdicts_in_fewer_steps(pile):
    scene, cands = pile
    assert len(cands) >= 10
    exact, exact_steps = _verdicts(scene, cands, "exact")
    fast, fast_steps = _verdicts(scene, cands, "fast")
    assert any(r.success for r in exact) and not all(r.success for r in exact)
    agree = sum(a.success == b.success for a, b in zip(exact, fast, strict=True))
    assert agree >= len(cands) - 1  # at most the one a 10 µm shift would change as well
    assert fast_steps < exact_steps
    # the same physics from the same state gives the same verdicts (sleeping is deterministic)
    again, _ = _verdicts(scene, cands, "fast")
    assert [r.success for r in again] == [r.success for r in fast]


def test_fast_physics_ends_a_grasp_on_air_after_the_close(pile):
    scene, cands = pile
    c = cands[0]
    # the same grasp 25 cm beside its object, over bare table: the fingers close on nothing
    away = c.position + np.array([0.0, 0.25 if c.position[1] < 0 else -0.25, 0.0])
    fast, exact = GraspTrials(scene, physics="fast"), GraspTrials(scene, physics="exact")
    rf, re = (t.trial(away, c.yaw, c.opening_m, c.body) for t in (fast, exact))
    assert rf.reason == re.reason == Failure.MISSED and not rf.success
    assert fast.steps < 0.7 * exact.steps  # no lift, no hold
    exact.reset()


def test_unknown_trial_physics_is_refused(tmp_path, pile):
    scene, _ = pile
    with pytest.raises(ValueError, match="exact, fast"):
        GraspTrials(scene, physics="quick")
    with pytest.raises(DatasetError, match="--trial-physics"):
        DatasetConfig(out=str(tmp_path), trial_physics="quick")


def test_bench_trials_compares_physics_on_the_same_candidates():
    s = bench_trials(BenchTrialsConfig(scenes=1, objects="2", scene_types="clutter"))
    rows = s["physics"]
    assert set(rows) == {"exact", "fast", "exact+shift"}
    assert rows["exact"]["verdicts_differing_from_exact"] == 0
    assert len({r["trials"] for r in rows.values()}) == 1 and rows["exact"]["trials"] > 0
    assert rows["fast"]["steps_per_trial"] < rows["exact"]["steps_per_trial"]
    assert "provenance" in s


@pytest.mark.parametrize("argv, needle", [(["--objects", "many"], "--objects"), (["--families", "nope"], "nope"),
                                         (["--scenes", "0"], "--scenes")])
def test_bench_trials_bad_input_is_one_line_and_exit_2(argv, needle, capsys):
    from pipelines._cli import run_cli

    assert run_cli(main, argv) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and needle in err[0]
