"""Reliability battery: every user mistake is one stderr line + exit 2 with nothing half-written; faults end
cleanly; the same seed gives the same result; nothing is ever unpickled."""

from __future__ import annotations

import os
import pathlib
import re
import signal
import subprocess
import sys
import time

import mujoco
import numpy as np
import pytest

ROOT = pathlib.Path(__file__).resolve().parents[1]


def run(module: str, *args: str, cwd=None) -> subprocess.CompletedProcess:
    env = {k: v for k, v in os.environ.items() if k not in ("DISPLAY", "WAYLAND_DISPLAY")}
    env["MUJOCO_GL"] = "egl"
    return subprocess.run([sys.executable, "-m", module, *args], capture_output=True, text=True, timeout=180,
                          env=env, cwd=cwd or ROOT)


def assert_user_error(r: subprocess.CompletedProcess, needle: str) -> None:
    lines = r.stderr.strip().splitlines()
    assert r.returncode == 2, (r.returncode, r.stderr)
    assert len(lines) == 1 and "Traceback" not in r.stderr, r.stderr
    assert re.search(needle, lines[0]), lines[0]


@pytest.fixture(scope="module")
def files(tmp_path_factory):
    d = tmp_path_factory.mktemp("bad")
    (d / "empty.mcap").write_bytes(b"")
    (d / "text.mcap").write_text("this is not an MCAP file\n" * 10)
    (d / "garbage.safetensors").write_bytes(os.urandom(256))
    (d / "nomesh").mkdir()
    (d / "nomesh" / "notes.txt").write_text("no meshes here")
    blocker = d / "a_file"
    blocker.write_text("x")
    return d


@pytest.mark.parametrize("module, args, needle", [
    ("pipelines.pick", ["--scene", "moon"], r"unknown scene 'moon'.*clutter, packed, pile, single"),
    ("pipelines.pick", ["--planner", "psychic"],
     r"unknown planner 'psychic'.*ranet, ranet-raw, ranet-dense, oracle, sim-oracle, ranet-lookahead, naive"),
    ("pipelines.pick", ["--objects", "0"], r"positive"),
    ("pipelines.pick", ["--depth-noise", "fog"], r"unknown depth noise 'fog'.*none, gaussian, stereo"),
    ("pipelines.evaluate", ["--seed-blocks", "0", "--out", "{tmp}/sb"], r"seed-blocks"),
    ("pipelines.protocol_grid", ["--scenes", "moon", "--out", "{tmp}/grid"], r"moon"),
    ("pipelines.pick", ["--objects", "-2"], r"positive"),
    ("pipelines.evaluate", ["--scene", "moon", "--out", "{tmp}/ev"], r"valid scenes"),
    ("pipelines.train", ["--dataset", "{tmp}/none", "--out", "{tmp}/run", "--format", "voc"], r"format 'voc'"),
    ("pipelines.train", ["--dataset", "{tmp}/none", "--out", "{tmp}/run"], r"does not exist"),
    ("pipelines.detect", ["--dataset", "{tmp}/none", "--checkpoint", "{tmp}/garbage.safetensors",
                          "--json", "{tmp}/o.json"], r"does not exist|checkpoint"),
    ("pipelines.pick", ["--objects-dir", "{tmp}/missing_dir"], r"does not exist"),
    ("pipelines.pick", ["--objects-dir", "{tmp}/nomesh", "--no-log"], r"\.obj"),
    ("pipelines.pick", ["--planner", "ranet", "--checkpoint", "{tmp}/nothing.safetensors", "--no-log"],
     r"nothing\.safetensors"),
    ("pipelines.pick", ["--planner", "ranet", "--checkpoint", "{tmp}/garbage.safetensors", "--no-log"],
     r"garbage\.safetensors"),
    ("pipelines.replay", ["{tmp}/absent.mcap"], r"absent\.mcap"),
    ("pipelines.replay", ["{tmp}/empty.mcap"], r"empty|MCAP"),
    ("pipelines.replay", ["{tmp}/text.mcap"], r"MCAP"),
    ("pipelines.evaluate", ["--planner", "oracle", "--rounds", "1", "--out", "{tmp}/a_file/sub"], r"a_file"),
    ("pipelines.make_dataset", ["--out", "{tmp}/a_file/ds", "--scenes", "1"], r"a_file"),
    ("pipelines.make_dataset", ["--out", "{tmp}/ds0", "--scenes", "0"], r"--scenes"),
])
def test_user_mistakes_are_one_line_and_exit_2(files, module, args, needle):
    args = [a.replace("{tmp}", str(files)) for a in args]
    r = run(module, *args)
    assert_user_error(r, needle)
    # nothing half-written
    assert not (files / "run").exists() and not (files / "ds0").exists()


def test_checkpoint_with_wrong_shapes_is_a_clear_error(tmp_path):
    from ranet.checkpoint import load_checkpoint, save_checkpoint
    from ranet.data import Normalization
    from ranet.errors import RanetError
    from ranet.model import RanetConfig, build_model

    save_checkpoint(str(tmp_path), build_model(RanetConfig(base_width=8)), Normalization())
    cfg = (tmp_path / "config.json").read_text().replace('"base_width": 8', '"base_width": 16')
    (tmp_path / "config.json").write_text(cfg)
    with pytest.raises(RanetError, match="shape|mismatch|does not match"):
        load_checkpoint(str(tmp_path))


@pytest.mark.parametrize("kind", ["nan", "zeros", "holes"])
def test_bad_depth_values_are_filled_not_crashed(kind):
    from pipelines.picking import NaivePlanner
    from pipelines.picking import fill_depth_or_raise as fill_depth
    from scenes.camera import Camera
    from scenes.scene import CAMERA_NAME, IMAGE_SIZE, build_scene

    scene = build_scene("single", rng=3)
    cam = Camera(scene.model, CAMERA_NAME, IMAGE_SIZE, IMAGE_SIZE)
    frame = cam.render(scene.data)
    cam.close()
    d = frame.depth.copy()
    rng = np.random.default_rng(0)
    mask = rng.random(d.shape) < 0.2
    d[mask] = {"nan": np.nan, "zeros": 0.0, "holes": -1.0}[kind]
    filled = fill_depth(d)
    assert np.all(np.isfinite(filled)) and np.all(filled > 0)
    assert np.abs(filled - frame.depth).max() < 0.2
    from dataclasses import replace

    grasps = NaivePlanner().plan(replace(frame, depth=d), scene, rng).grasps
    assert grasps


def test_depth_of_the_wrong_shape_is_a_clear_error():
    from ranet.detector import GraspDetector
    from ranet.errors import RanetError
    from ranet.model import RanetConfig, build_model

    det = GraspDetector(build_model(RanetConfig(base_width=8)), precision="fp32")
    with pytest.raises(RanetError, match=r"\(10, 12\)|shape"):
        det.detect(np.zeros((8, 8, 3), np.uint8), np.ones((10, 12), np.float32))


def test_sigint_during_pick_leaves_a_closed_readable_log(tmp_path):
    from pipelines.recording import read_log

    env = {k: v for k, v in os.environ.items() if k not in ("DISPLAY", "WAYLAND_DISPLAY")}
    env["MUJOCO_GL"] = "egl"
    p = subprocess.Popen([sys.executable, "-m", "pipelines.pick", "--scene", "pile", "--planner", "oracle",
                          "--objects", "8", "--seed", "2", "--log-dir", str(tmp_path)], cwd=ROOT, env=env,
                         stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    log = tmp_path / "pile_oracle_seed2.mcap"
    # interrupt after the first attempt of an 8-object pile round: pick defers it to the next physics step
    t_end = time.time() + 120
    while time.time() < t_end:
        line = p.stdout.readline()
        if not line or line.startswith("attempt 0"):
            break
    p.send_signal(signal.SIGINT)
    out, err = p.communicate(timeout=60)
    assert p.returncode == 130, (p.returncode, err)
    assert "Traceback" not in err
    ep = read_log(str(log))
    assert ep.steps, "no step was logged"
    r = run("pipelines.replay", str(log), "--summary")
    assert r.returncode == 0, r.stderr
    assert "interrupted" in r.stdout or "KeyboardInterrupt" in r.stdout


def test_simulation_instability_ends_the_attempt_with_its_reason():
    from pipelines.picking import Round, RoundConfig

    rnd = Round(RoundConfig(scene="single", planner="oracle", seed=1))
    try:
        obj = rnd.scene.objects[0]
        # an impossible state: the object is thrown at 1e12 m/s
        dof = rnd.scene.model.jnt_dofadr[rnd.scene.model.body_jntadr[obj.body_id]]
        original_step = rnd.arm.execute

        def execute_with_blowup(traj, on_step=None, **kw):
            rnd.scene.data.qvel[dof : dof + 3] = 1e12
            return original_step(traj, on_step=on_step, **kw)

        rnd.arm.execute = execute_with_blowup
        res = rnd.run()
    finally:
        rnd.close()
    assert res.attempts and not res.attempts[0].success
    assert res.attempts[0].reason == "unstable"
    assert res.stop_reason == "simulation unstable"


def test_same_seed_gives_identical_final_states():
    from pipelines.picking import Round, RoundConfig

    finals = []
    for _ in range(2):
        rnd = Round(RoundConfig(scene="clutter", objects=3, planner="oracle", seed=21))
        res = rnd.run()
        finals.append((rnd.scene.data.qpos.copy(), rnd.scene.data.time, [a.success for a in res.attempts]))
        rnd.close()
    np.testing.assert_array_equal(finals[0][0], finals[1][0])
    assert finals[0][1:] == finals[1][1:]


def test_nothing_is_ever_unpickled():
    offenders = []
    for path in [*ROOT.glob("ranet/**/*.py"), *ROOT.glob("robot/**/*.py"), *ROOT.glob("scenes/**/*.py"),
                 *ROOT.glob("pipelines/**/*.py")]:
        text = path.read_text()
        if re.search(r"\bimport pickle\b|\bpickle\.load|\bcloudpickle\b", text):
            offenders.append(f"{path}: pickle")
        for m in re.finditer(r"torch\.load\(([^)]*)\)", text):
            if "weights_only=True" not in m.group(1):
                offenders.append(f"{path}: {m.group(0)}")
    assert not offenders, offenders


def test_mujoco_warnings_are_counted_by_the_controller():
    # A sanity check that the instability detector reads MuJoCo's own warning counters.
    from robot.controller import ArmController
    from scenes.scene import build_scene

    scene = build_scene("single", rng=0)
    arm = ArmController(scene.model, scene.data)
    assert arm.stable()
    scene.data.qacc_warmstart[:] = np.nan
    scene.data.qvel[:] = np.nan
    mujoco.mj_step(scene.model, scene.data)
    assert not arm.stable()
