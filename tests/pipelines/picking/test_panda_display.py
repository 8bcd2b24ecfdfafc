"""The Panda meshes in a round's pictures (pipelines.picking.display, replay --arm): a display copy of the round's
scene rebuilt byte for byte, the same round and the same observations with the meshes, replays that show them."""

import copy
import os
import subprocess
import sys

os.environ.setdefault("MUJOCO_GL", "egl")

import cv2  # noqa: E402
import mujoco  # noqa: E402
import numpy as np  # noqa: E402
import pytest  # noqa: E402

from pipelines.picking import Round, RoundConfig, run_round  # noqa: E402
from pipelines.picking.display import display_twin, logged_config, model_bytes, rebuild_scene  # noqa: E402
from pipelines.recording import read_log, render_still  # noqa: E402
from robot import visual  # noqa: E402
from scenes.camera import Camera  # noqa: E402
from scenes.scene import CAMERA_NAME, IMAGE_SIZE, Scene  # noqa: E402
from tests.pipelines.recording.test_episode_log import record_demo  # noqa: E402

needs_meshes = pytest.mark.skipif(not visual.panda_meshes_available(),
                                  reason="the panda-meshes extra (gymnasium-robotics) is not installed")
CFG = RoundConfig(scene="single", planner="oracle", seed=0, place="bin")


def _replay(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "pipelines.replay", *args], capture_output=True, text=True,
                          timeout=300)


@pytest.fixture(scope="module")
def pair():
    """The round's scene and its display twin as a second, independent scene in the same state."""
    scene, spec = rebuild_scene(CFG)
    twin = visual.DisplayTwin(spec, scene.model)
    twin.pull(scene.model, scene.data)
    return scene, Scene(scene.name, twin.model, twin.data, copy.deepcopy(scene.objects), scene.seed)


@pytest.fixture(scope="module")
def round_log(tmp_path_factory):
    path = tmp_path_factory.mktemp("panda") / "single.mcap"
    res = run_round(CFG, log_path=str(path))
    assert res.attempts
    return path


def _state(model, data) -> np.ndarray:
    sig = mujoco.mjtState.mjSTATE_INTEGRATION
    buf = np.empty(mujoco.mj_stateSize(model, sig))
    mujoco.mj_getState(model, data, buf, sig)
    return buf


def _facts(res) -> dict:
    """A round's result without its wall-clock times."""
    d = res.to_dict()
    d.pop("wall_s")
    for att in d["attempts"]:
        att.pop("timings")
    return d


@needs_meshes
def test_a_pick_round_is_bit_identical_with_the_meshes(pair):
    plain, meshed = pair
    assert visual.has_panda_meshes(meshed.model) and not visual.has_panda_meshes(plain.model)
    a = Round(CFG, scene=plain).run()
    b = Round(CFG, scene=meshed).run()
    assert a.attempts and a.successes and _facts(a) == _facts(b)
    assert np.array_equal(_state(plain.model, plain.data), _state(meshed.model, meshed.data))


@needs_meshes
def test_the_observation_never_sees_the_meshes(pair):
    plain, meshed = pair
    q = np.array([0.0, 0.2, 0.0, -2.0, 0.0, 2.2, 0.785])  # the hand over the table, in the camera's view
    frames, shown = [], []
    for scene in (plain, meshed):
        data = mujoco.MjData(scene.model)
        mujoco.mj_setState(scene.model, data, _state(scene.model, scene.data), mujoco.mjtState.mjSTATE_INTEGRATION)
        data.qpos[:7] = q
        mujoco.mj_forward(scene.model, data)
        cam = Camera(scene.model, CAMERA_NAME, IMAGE_SIZE, IMAGE_SIZE)
        frames.append(cam.render(data, segmentation=True))
        r = mujoco.Renderer(scene.model, IMAGE_SIZE, IMAGE_SIZE)
        r.update_scene(data, camera=cam.cam_id, scene_option=visual.scene_option(scene.model))
        shown.append(r.render().copy())
        r.close()
        cam.close()
    a, b = frames
    hand = plain.model.body("hand").id
    assert np.count_nonzero(a.segmentation == hand) > 100  # the arm is in view: the test is not vacuous
    assert np.array_equal(a.rgb, b.rgb) and np.array_equal(a.depth, b.depth)
    assert np.array_equal(a.segmentation, b.segmentation)
    assert np.array_equal(a.K, b.K) and np.array_equal(a.T_world_cam, b.T_world_cam)
    assert np.array_equal(shown[0], a.rgb) and not np.array_equal(shown[1], a.rgb)  # a picture shows them


@needs_meshes
def test_the_rebuilt_scene_is_the_rounds_model_byte_for_byte():
    rnd = Round(CFG)
    try:
        twin, why = display_twin(CFG, rnd.scene.model)
    finally:
        rnd.close()
    assert twin is not None, why
    assert visual.has_panda_meshes(twin.model)
    other = RoundConfig(scene="single", planner="oracle", seed=1, place="bin")
    twin, why = display_twin(other, rnd.scene.model)  # another seed's scene: refused, with the reason
    assert twin is None and "not the round's model" in why


@needs_meshes
def test_replay_draws_a_logged_round_with_the_meshes(round_log, tmp_path):
    log = read_log(str(round_log))
    assert logged_config(log.metadata).scene == "single"
    outs = {}
    for arm in ("meshes", "capsules", "auto"):
        png = tmp_path / f"{arm}.png"
        r = _replay(str(round_log), "--frame-png", str(png), "--at-attempt", "0", "--view", "150,-22,1.25,0.3,0,0.35",
                    "--arm", arm)
        assert r.returncode == 0, r.stderr
        assert r.stderr == ""
        outs[arm] = cv2.imread(str(png))
    assert np.array_equal(outs["auto"], outs["meshes"])
    assert not np.array_equal(outs["meshes"], outs["capsules"])
    _, still = render_still(log, None, "overhead", 320, 240)  # the library default: the log's own model
    assert still.shape == (240, 240 * 4 // 3, 3)
    assert model_bytes(log.load_model()) == log.model_mjb


def test_replay_arm_meshes_on_a_log_without_a_round_says_why_in_one_line(tmp_path):
    path = tmp_path / "demo.mcap"
    record_demo(path)
    r = _replay(str(path), "--frame-png", str(tmp_path / "x.png"), "--arm", "meshes")
    assert r.returncode == 2
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1 and "--arm meshes" in lines[0]
    r = _replay(str(path), "--frame-png", str(tmp_path / "y.png"))  # auto: the capsules, quietly
    assert r.returncode == 0 and r.stderr == "", r.stderr
