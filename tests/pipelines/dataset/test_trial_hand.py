"""Labels made by the arm itself (``make_dataset --trial-hand arm``, issue 25 round 16): the loop's IK, straight
descent, close, lift and hold, on a copy of each labelled state's objects."""

import json

import numpy as np
import pytest

from pipelines.dataset import DatasetConfig, DatasetError, make_dataset
from pipelines.make_dataset import main
from pipelines.picking.planners.twin import ArmTrials
from pipelines.picking.trials import build_trial_scene, copy_scene, render_observation, sample_candidates


@pytest.fixture(scope="module")
def pile():
    rng = np.random.default_rng([21, 4])
    scene = build_trial_scene(rng, 3, scene="pile", families="seen")
    cands = sample_candidates(render_observation(scene), scene, rng, n_centres=1, n_angles=2)
    assert len(cands) >= 3
    return scene, cands


def test_the_arm_tries_a_datasets_candidates_by_the_datasets_body_ids_and_leaves_its_scene_alone(pile):
    scene, cands = pile
    qpos = scene.data.qpos.copy()
    arm = ArmTrials.on_objects_of(scene)
    first = [arm.trial(c.position, c.yaw, c.opening_m, c.body) for c in cands[:3]]
    np.testing.assert_array_equal(scene.data.qpos, qpos)  # the dataset's scene is never stepped
    assert arm.trials == 3 and arm.steps > 0
    # the same trials on a copy of the same state, by the copy's own body ids: the same outcomes, exactly
    copy = copy_scene(scene, arm=True)
    by_copy = {o.body_id: c.body_id for o, c in zip(scene.objects, copy.objects, strict=True)}
    again = ArmTrials(copy)
    for c, r in zip(cands[:3], first, strict=True):
        assert again.trial(c.position, c.yaw, c.opening_m, by_copy[c.body]) == r
    assert any(r.success for r in first)
    # a grasp whose pads close 5 cm above its object holds nothing
    c = next(c for c, r in zip(cands, first, strict=False) if r.success)
    assert not arm.trial(c.position + (0.0, 0.0, 0.05), c.yaw, c.opening_m, c.body).success


def _cfg(out, **kw):
    return DatasetConfig(out=str(out), scenes=1, seed=3, objects_per_scene=2, scene_types="pile", families="seen",
                         centres=1, angles=2, retests=0, **kw)


def test_an_arm_labelled_dataset_has_the_floating_ones_images_and_its_own_labels(tmp_path):
    make_dataset(_cfg(tmp_path / "floating"))
    make_dataset(_cfg(tmp_path / "arm", trial_hand="arm"))
    for name in ("s000000_0_RGB.png", "s000000_0_perfect_depth.tiff"):  # the same scene, seen the same way
        assert (tmp_path / "arm" / name).read_bytes() == (tmp_path / "floating" / name).read_bytes()
    info = {h: json.loads((tmp_path / h / "index.json").read_text()) for h in ("floating", "arm")}
    assert info["arm"]["config"]["trial_hand"] == "arm"
    arm, floating = info["arm"]["scenes"]["s000000"], info["floating"]["scenes"]["s000000"]
    assert arm["candidates"] == floating["candidates"] == arm["grasps"] + arm["negatives"]
    assert arm["trials"] >= arm["candidates"] and arm["steps"] > 0
    # resuming with the other hand is refused: the labels would mix
    with pytest.raises(DatasetError, match="trial_hand"):
        make_dataset(_cfg(tmp_path / "arm"))


def test_an_unknown_trial_hand_is_one_line_naming_the_choices_and_exit_2(tmp_path, capsys):
    from pipelines._cli import run_cli

    with pytest.raises(DatasetError, match="unknown --trial-hand 'claw'; valid: floating, arm"):
        _cfg(tmp_path, trial_hand="claw")
    assert run_cli(main, ["--out", str(tmp_path / "d"), "--scenes", "1", "--trial-hand", "claw"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "--trial-hand" in err[0] and "floating" in err[0]
