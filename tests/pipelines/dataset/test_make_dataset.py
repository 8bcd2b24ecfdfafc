import hashlib
import json
import math

import cv2
import numpy as np
import pytest

from pipelines.make_dataset import DatasetConfig, make_dataset, stereo_like_depth
from pipelines.picking.trials import GraspTrials, build_trial_scene, render_observation, sample_candidates
from ranet.data import jacquard_angle_to_image, open_dataset, split_entries


def _small(out, **kw) -> DatasetConfig:
    base = dict(out=str(out), scenes=3, seed=0, objects_per_scene=1, centres=3, angles=4, retests=1)
    base.update(kw)
    return DatasetConfig(**base)


@pytest.fixture(scope="module")
def small_dataset(tmp_path_factory):
    out = tmp_path_factory.mktemp("sim")
    report = make_dataset(_small(out))
    return out, report


def _digest(folder) -> dict:
    return {p.name: hashlib.sha256(p.read_bytes()).hexdigest() for p in sorted(folder.iterdir())
            if p.name.endswith((".png", ".tiff", ".txt"))}


def test_dataset_reads_back_through_the_jacquard_reader(small_dataset):
    out, report = small_dataset
    ds = open_dataset(out, "jacquard")
    assert len(ds) == 3 and report["scenes"] == 3
    index = json.loads((out / "index.json").read_text())["scenes"]
    assert sorted(index) == ["s000000", "s000001", "s000002"]
    for e in ds.entries:
        assert e.object_ids == tuple(index[e.name.rsplit("_", 1)[0]]["object_ids"])
    stereo = open_dataset(out, "jacquard", depth="stereo_depth")
    assert len(stereo) == 3
    train, test = split_entries(ds.entries, "object", seed=0, test_fraction=0.34)
    assert not {o for e in train for o in e.object_ids} & {o for e in test for o in e.object_ids}
    assert report["grasps_per_scene"] > 0 and report["trials_per_scene"] >= report["grasps_per_scene"]


def test_every_written_grasp_lies_on_an_object(small_dataset):
    from scenes.camera import intrinsics_from_fovy
    from scenes.scene import CAMERA_FOVY_DEG, CAMERA_POS, IMAGE_SIZE

    out, _ = small_dataset
    fx = intrinsics_from_fovy(CAMERA_FOVY_DEG, IMAGE_SIZE, IMAGE_SIZE)[0, 0]
    max_opening_px = 0.08 * fx / (CAMERA_POS[2] - 0.12)  # 80 mm seen on top of an object at most 12 cm tall
    n = 0
    for gfile in sorted(out.glob("*_grasps.txt")):
        mask = cv2.imread(str(gfile).replace("_grasps.txt", "_mask.png"), cv2.IMREAD_GRAYSCALE)
        for line in gfile.read_text().splitlines():
            x, y, theta, opening, jaw = (float(v) for v in line.split(";"))
            assert mask[int(round(y)), int(round(x))] == 255
            assert 0 < opening <= max_opening_px and jaw > 0
            assert -math.pi / 2 < jacquard_angle_to_image(theta) <= math.pi / 2
            n += 1
    assert n > 0


def test_same_seed_writes_identical_files_and_resume_skips(small_dataset, tmp_path):
    out, _ = small_dataset
    again = tmp_path / "again"
    make_dataset(_small(again, scenes=2))
    first = _digest(out)
    second = _digest(again)
    assert second and all(first[k] == v for k, v in second.items())
    # resuming to 3 scenes only labels the missing one
    report = make_dataset(_small(again, scenes=3))
    assert report["scenes_this_run"] == 1 and _digest(again) == first


def test_resume_with_other_settings_is_refused(small_dataset):
    from pipelines.dataset import DatasetError as PipelineError

    out, _ = small_dataset
    with pytest.raises(PipelineError, match="seed"):
        make_dataset(_small(out, seed=5))


def test_kept_grasp_succeeds_again_when_retested():
    rng = np.random.default_rng([7, 0])
    scene = build_trial_scene(rng, 1)
    frame = render_observation(scene)
    cands = sample_candidates(frame, scene, rng, n_centres=3, n_angles=4)
    trials = GraspTrials(scene)
    kept = [c for c in cands if trials.trial(c.position, c.yaw, c.opening_m, c.body).success]
    assert kept, "no candidate held"
    c = kept[0]
    # the same trial from the same settled state is repeatable
    again = trials.trial(c.position, c.yaw, c.opening_m, c.body)
    assert again.success and again.rise_m >= 0.10


def test_stereo_depth_has_noise_and_holes_but_keeps_the_scene():
    depth = np.full((64, 64), 0.7, np.float32)
    depth[20:40, 20:40] = 0.65
    noisy = stereo_like_depth(depth, np.random.default_rng(0))
    valid = noisy > 0
    assert 0.5 < valid.mean() < 1.0
    assert np.abs(noisy[valid] - depth[valid]).max() < 0.01
    assert not np.array_equal(noisy[valid], depth[valid])


@pytest.mark.parametrize("kw, needle", [({"scenes": 0}, "--scenes"), ({"objects_per_scene": 0}, "objects-per-scene"),
                                        ({"objects_dir": "/no/such/dir"}, "does not exist")])
def test_bad_config_is_a_user_error(tmp_path, kw, needle):
    from pipelines.dataset import DatasetError as PipelineError

    with pytest.raises(PipelineError, match=needle):
        _small(tmp_path, **kw)


def test_pile_dataset_of_two_family_sides_splits_by_family(tmp_path):
    """A tiny dataset of piles and packed scenes (1-4 objects) generated on each side of the family split, in
    sub-folders of one folder: it reads back, records each scene's layout and families, and the family split
    puts every held-out-family image on the test side and none on the training side."""
    from scenes.objects import HELD_OUT_FAMILIES, resolve_families

    seen_cfg = _small(tmp_path / "seen", scenes=3, objects_per_scene=4, min_objects=1,
                      scene_types="pile,packed", families="seen", centres=1, angles=2, retests=0)
    held_cfg = _small(tmp_path / "held_out", scenes=2, seed=7, objects_per_scene=4, min_objects=1,
                      scene_types="pile,packed", families="held-out", centres=1, angles=2, retests=0)
    make_dataset(seen_cfg)
    make_dataset(held_cfg)
    seen = set(resolve_families("seen"))
    for side, allowed in (("seen", seen), ("held_out", set(HELD_OUT_FAMILIES))):
        index = json.loads((tmp_path / side / "index.json").read_text())["scenes"]
        assert {s["layout"] for s in index.values()} <= {"pile", "packed"}
        assert all(1 <= len(s["shapes"]) <= 4 and set(s["shapes"]) <= allowed for s in index.values())
    ds = open_dataset(tmp_path, "jacquard")
    assert len(ds) == 5
    ids = [o for e in ds.entries for o in e.object_ids]
    assert len(ids) == len(set(ids))  # the sides' scene names repeat, their object ids do not
    train, test = split_entries(ds.entries, "family", holdout_families=HELD_OUT_FAMILIES)
    assert len(train) == 3 and len(test) == 2
    assert not {f for e in train for f in e.families} & {f for e in test for f in e.families}
    with pytest.raises(Exception, match="needs held-out families"):
        split_entries(ds.entries, "family")


def test_dataset_options_check_families_and_scene_types(tmp_path):
    with pytest.raises(Exception, match="unknown object family 'spoon'"):
        _small(tmp_path, families="spoon")
    with pytest.raises(Exception, match="unknown dataset scene type 'heap'"):
        _small(tmp_path, scene_types="pile,heap")
    with pytest.raises(Exception, match="object range"):
        _small(tmp_path, objects_per_scene=2, min_objects=3)


def test_a_scene_that_cannot_be_built_is_skipped_and_the_dataset_goes_on(tmp_path, monkeypatch):
    import pipelines.picking.trials as trials
    from scenes.errors import SceneError

    real = trials.build_trial_scene
    calls = []

    def flaky(rng, n, **kw):  # the second scene's objects never settle
        calls.append(n)
        if len(calls) == 2:
            raise SceneError("could not settle scene 'clutter' with all objects on the table after 5 tries")
        return real(rng, n, **kw)

    monkeypatch.setattr(trials, "build_trial_scene", flaky)
    report = make_dataset(_small(tmp_path / "d", scenes=3))
    index = json.loads((tmp_path / "d" / "index.json").read_text())["scenes"]
    assert "could not settle" in index["s000001"]["skipped"] and report["scenes_skipped"] == 1
    assert len(open_dataset(tmp_path / "d", "jacquard")) == 2  # no files for the skipped scene


def test_failed_trials_are_written_as_explicit_negatives(small_dataset):
    out, report = small_dataset
    index = json.loads((out / "index.json").read_text())["scenes"]
    ds = open_dataset(out, "jacquard")
    total = 0
    for e in ds.entries:
        s = ds.load(e)
        info = index[e.name.rsplit("_", 1)[0]]
        assert len(s.negatives) == info["negatives"] and len(s.grasps) == info["grasps"]
        assert info["grasps"] + info["negatives"] == info["candidates"]  # every candidate tried is a label
        total += info["negatives"]
    assert total > 0 and report["negatives_per_scene"] == pytest.approx(total / 3)
    assert report["labels_per_cpu_s"] > report["positives_per_cpu_s"] > 0


def test_on_policy_mining_labels_the_networks_candidates_and_the_states_after_each_pick(tmp_path):
    """With a checkpoint, every state's first trials are the network's own candidates; after a state, the object
    that held is taken out and the heap that is left is labelled as the next image of the scene."""
    from ranet.checkpoint import DEFAULT_CHECKPOINT

    cfg = _small(tmp_path / "mined", scenes=1, objects_per_scene=3, scene_types="pile", states=3,
                 checkpoint=DEFAULT_CHECKPOINT, mine_top=4, retests=0)
    make_dataset(cfg)
    info = json.loads((tmp_path / "mined" / "index.json").read_text())["scenes"]["s000000"]
    states = info["states"]
    assert 2 <= len(states) <= 3 and all(st["network_candidates"] == 4 for st in states)
    assert info["grasps"] + info["negatives"] == info["candidates"]
    ds = open_dataset(tmp_path / "mined", "jacquard")
    assert [e.name for e in ds.entries] == [f"s000000_{k}" for k in range(len(states))]
    masks = [cv2.imread(str(tmp_path / "mined" / f"s000000_{k}_mask.png"), cv2.IMREAD_GRAYSCALE) > 0
             for k in range(len(states))]
    assert masks[1].sum() < masks[0].sum()  # an object was taken out between the states


def test_domain_randomisation_parts_each_with_a_flag(tmp_path):
    from pipelines.dataset.generate import randomize_scene
    from scenes.scene import CAMERA_NAME, build_scene

    def fovy(parts):
        scene = build_scene("single", np.random.default_rng(3), randomize=lambda s, r: randomize_scene(s, r, parts))
        return float(scene.model.cam_fovy[scene.model.camera(CAMERA_NAME).id])

    nominal = fovy(())
    assert fovy(("lights", "table", "camera")) == nominal  # the default leaves the intrinsics alone
    jittered = fovy(("intrinsics",))
    assert jittered != nominal and abs(jittered - nominal) <= 2.0
    with pytest.raises(Exception, match="unknown --randomize part 'sky'"):
        _small(tmp_path, randomize_parts="lights,sky")
