"""A trial's lift timed like the arm's (``make_dataset --trial-lift-s``, issue 25 round 7)."""

import numpy as np
import pytest

from pipelines.dataset import DatasetConfig, DatasetError
from pipelines.make_dataset import main
from pipelines.picking.execute import LINE_STEP_M, GraspExecutor
from pipelines.picking.protocol import LIFT_HEIGHT_M
from pipelines.picking.trials import (
    ARM_LIFT_S,
    GraspTrials,
    TrialTiming,
    build_trial_scene,
    render_observation,
    sample_candidates,
)


def test_arm_lift_s_is_how_long_the_arms_straight_lift_takes():
    import inspect

    from robot.ik import IKSolver
    from robot.trajectory import plan_path_trajectory

    speed = inspect.signature(GraspExecutor.__init__).parameters["speed_fraction"].default
    ik = IKSolver()
    for xy, yaw in [((0.5, 0.0), 0.3), ((0.42, 0.18), -1.0), ((0.62, -0.12), 1.2)]:
        grasp, _ = ik.solve_top_down(np.array([*xy, 0.03]), yaw)
        lift, _ = ik.solve_top_down(np.array([*xy, 0.03 + LIFT_HEIGHT_M]), yaw, q_init=grasp.q)
        assert grasp.success and lift.success
        traj = plan_path_trajectory(ik.line_path(grasp.q, lift.q, LINE_STEP_M), speed_fraction=speed, dt=0.002)
        assert traj.duration_s == pytest.approx(ARM_LIFT_S, rel=0.05)


def test_a_slower_lift_runs_more_steps_from_the_same_state_and_is_deterministic():
    rng = np.random.default_rng([11, 2])
    scene = build_trial_scene(rng, 2, scene="clutter", families="seen")
    cands = sample_candidates(render_observation(scene), scene, rng, n_centres=2, n_angles=2)
    assert cands
    c = cands[0]
    runs = {}
    for lift_s in (0.25, ARM_LIFT_S, ARM_LIFT_S):
        t = GraspTrials(scene, TrialTiming(lift_s=lift_s), physics="exact")
        r = t.trial(c.position, c.yaw, c.opening_m, c.body)
        t.reset()
        runs.setdefault(lift_s, []).append((r, t.steps))
    (fast, fast_steps), = runs[0.25]
    (slow, slow_steps), (again, again_steps) = runs[ARM_LIFT_S]
    assert slow_steps - fast_steps == round((ARM_LIFT_S - 0.25) / scene.model.opt.timestep)
    assert (again, again_steps) == (slow, slow_steps)


@pytest.mark.parametrize("lift_s", [0.0, -1.0, 9.0, float("nan")])
def test_a_lift_time_out_of_range_is_refused(tmp_path, lift_s):
    with pytest.raises(DatasetError, match="--trial-lift-s"):
        DatasetConfig(out=str(tmp_path), trial_lift_s=lift_s)


def test_make_dataset_bad_lift_time_is_one_line_and_exit_2(tmp_path, capsys):
    from pipelines._cli import run_cli

    assert run_cli(main, ["--out", str(tmp_path / "d"), "--scenes", "1", "--trial-lift-s", "0"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "--trial-lift-s" in err[0]


def test_a_dataset_made_with_one_lift_time_does_not_resume_with_another(tmp_path):
    from pipelines.dataset import make_dataset

    out = str(tmp_path / "d")
    cfg = dict(out=out, scenes=1, objects_per_scene=1, centres=1, angles=1, retests=0, randomize=False)
    make_dataset(DatasetConfig(**cfg, trial_lift_s=ARM_LIFT_S))
    with pytest.raises(DatasetError, match="trial_lift_s"):
        make_dataset(DatasetConfig(**cfg))
