"""EpisodeRecorder on a tiny model: Foxglove schemas, attachments, metadata, crash safety."""

import json
import math
import subprocess
import sys
from dataclasses import dataclass, field

import mujoco
import numpy as np
import pytest
from mcap.reader import make_reader

from pipelines.recording import EpisodeRecorder, mj_quat_to_xyzw, read_log
from scenes.camera import RgbdFrame, camera_pose, intrinsics_from_fovy

TINY_XML = """
<mujoco model="tiny">
  <option timestep="0.002" integrator="implicitfast" cone="elliptic"/>
  <visual><global offwidth="160" offheight="120"/></visual>
  <worldbody>
    <light pos="0 0 2"/>
    <geom name="floor" type="plane" size="1 1 0.1" rgba="0.8 0.8 0.8 1"/>
    <camera name="overhead" pos="0 0 1.2" fovy="60"/>
    <camera name="side" pos="1.2 0 0.3" xyaxes="0 1 0 0 0 1" fovy="60"/>
    <body name="box" pos="0.2 0 0.05">
      <freejoint name="box_joint"/>
      <geom type="box" size="0.05 0.05 0.05" rgba="0.9 0.2 0.2 1" mass="0.2"/>
    </body>
    <body name="arm" pos="0 0 0.1">
      <joint name="hinge" type="hinge" axis="0 0 1" damping="0.5"/>
      <geom type="capsule" fromto="0 0 0 0.3 0 0" size="0.02" rgba="0.2 0.4 0.9 1"/>
    </body>
  </worldbody>
  <actuator><position name="servo" joint="hinge" kp="20"/></actuator>
</mujoco>
"""

W, H = 64, 48


@dataclass
class FakeGrasp:
    position: np.ndarray
    yaw: float
    width_m: float
    quality: float
    image: dict = field(default_factory=dict)


@dataclass
class FakeAttempt:
    index: int
    success: bool
    reason: str
    object: str | None = None
    shape: str | None = None
    grasp: dict | None = None
    candidates_tried: int = 1
    timings: dict = field(default_factory=dict)


def render_frame(renderer, model, data) -> RgbdFrame:
    renderer.update_scene(data, camera="overhead")
    rgb = renderer.render().copy()
    renderer.enable_depth_rendering()
    renderer.update_scene(data, camera="overhead")
    depth = renderer.render().astype(np.float32)
    renderer.disable_depth_rendering()
    K = intrinsics_from_fovy(float(model.cam_fovy[0]), W, H)
    return RgbdFrame(rgb, depth, K, camera_pose(model, data, "overhead"))


def record_demo(path, n_steps: int = 200, teleport: str = "reset", state_every: int = 1) -> dict:
    """Drive a recorder by hand; ``teleport``: 'reset' (call state_reset), 'silent' (don't) or 'none'."""
    model = mujoco.MjModel.from_xml_string(TINY_XML)
    data = mujoco.MjData(model)
    mujoco.mj_forward(model, data)
    renderer = mujoco.Renderer(model, H, W)
    box_adr = model.jnt_qposadr[model.joint("box_joint").id]
    meta = {"scene": "tiny", "planner": "test", "seed": 3, "checkpoint": None}
    try:
        with EpisodeRecorder(path, model, data, meta, state_every=state_every) as rec:
            # A teleport before the first frame (as Round does with the arm): caught at the frame.
            data.qpos[model.jnt_qposadr[model.joint("hinge").id]] = 0.3
            mujoco.mj_forward(model, data)
            for k in range(n_steps):
                if k % 50 == 0:
                    frame = render_frame(renderer, model, data)
                    rec.frame(frame, data)
                    q = np.linspace(0, 1, W * H, dtype=np.float32).reshape(H, W)
                    rec.maps(q, q * 0, q * 30)
                    rec.candidates([
                        FakeGrasp(np.array([0.2, 0.0, 0.05]), 0.3, 0.06, 0.9),
                        FakeGrasp(np.array([0.0, 0.1, 0.05]), -1.0, 0.04, 0.5,
                                  image={"u": 30.0, "v": 20.0, "angle": 0.5, "width_px": 12.0}),
                    ])
                data.ctrl[0] = 1.5 * math.sin(0.02 * k)
                mujoco.mj_step(model, data)
                rec.step(data)
                if k == n_steps // 2 and teleport != "none":
                    data.qpos[box_adr:box_adr + 3] = (-0.3, 0.3, 0.05)  # "park" the box
                    data.qvel[:6] = 0.0
                    mujoco.mj_forward(model, data)
                    if teleport == "reset":
                        rec.state_reset(data)
                if k % 100 == 99:
                    rec.attempt(FakeAttempt(k // 100, k == 99, "" if k == 99 else "missed", "box", "box",
                                            {"position": [0.2, 0.0, 0.05], "yaw": 0.3, "width_m": 0.06,
                                             "quality": 0.9},
                                            timings={"render": 0.01, "inference": 0.02, "total": 0.5}))
    finally:
        renderer.close()
    return {"model": model, "data": data}


@pytest.fixture(scope="module")
def demo_log(tmp_path_factory):
    path = tmp_path_factory.mktemp("logs") / "demo.mcap"
    record_demo(path)
    return path


def test_mcap_reader_sees_foxglove_schemas(demo_log):
    with open(demo_log, "rb") as f:
        reader = make_reader(f)
        summary = reader.get_summary()
        schemas = {c.topic: summary.schemas[c.schema_id].name for c in summary.channels.values() if c.schema_id}
        counts = {summary.channels[k].topic: v for k, v in summary.statistics.channel_message_counts.items()}
        attachments = {a.name: a for a in reader.iter_attachments()}
        metadata = {m.name: m.metadata for m in reader.iter_metadata()}
    assert schemas["/camera/rgb"] == "foxglove.RawImage"
    assert schemas["/camera/depth"] == "foxglove.RawImage"
    assert schemas["/camera/calibration"] == "foxglove.CameraCalibration"
    for k in ("quality", "angle", "width"):
        assert schemas[f"/ranet/{k}"] == "foxglove.RawImage"
    assert schemas["/grasps/candidates"] == "foxglove.ImageAnnotations"
    assert schemas["/grasp/chosen"] == "foxglove.PoseInFrame"
    assert schemas["/tf"] == "foxglove.FrameTransforms"
    assert counts["/camera/rgb"] == 4 and counts["/events"] == 2 and counts["/sim/step"] == 200
    assert counts["/tf"] >= 200 // 10  # 50 Hz at 2 ms steps
    assert "model.mjb" in attachments and "initial_state.f64" in attachments
    mujoco.MjModel.from_binary_path("m.mjb", {"m.mjb": bytes(attachments["model.mjb"].data)})
    ep = metadata["episode"]
    assert json.loads(ep["seed"]) == 3 and ep["scene"] == "tiny" and ep["planner"] == "test"
    versions = json.loads(ep["versions"])
    assert versions["mujoco"] == mujoco.__version__ and "numpy" in versions and "ranet-grasp" in versions
    assert metadata["episode_end"]["status"] == "closed" and metadata["episode_end"]["steps"] == "200"


def test_messages_decode(demo_log):
    from foxglove.messages import RawImage  # noqa: F401 - schema objects exist

    log = read_log(demo_log)
    assert log.truncated is None
    assert [e["result"] for e in log.events] == ["success", "failure"]
    assert log.events[1]["reason"] == "missed" and log.events[0]["timings"]["total"] == 0.5
    reasons = [r.reason for r in log.resets]
    assert reasons[0] == "initial" and reasons[1].startswith("sync") and "state_reset" in reasons
    assert all(s.state is not None for s in log.steps)
    with open(demo_log, "rb") as f:
        msgs = {}
        for _schema, channel, message in make_reader(f).iter_messages(topics=["/joint_states", "/camera/depth"]):
            msgs.setdefault(channel.topic, message)
    js = json.loads(msgs["/joint_states"].data)
    assert js["names"] == ["hinge"] and len(js["positions"]) == 1


def test_quaternion_conversion_is_xyzw():
    assert mj_quat_to_xyzw([1.0, 0.0, 0.0, 0.0]).tolist() == [0.0, 0.0, 0.0, 1.0]
    assert mj_quat_to_xyzw([0.5, 0.1, 0.2, 0.3]).tolist() == [0.1, 0.2, 0.3, 0.5]
    two = mj_quat_to_xyzw(np.array([[1.0, 0.0, 0.0, 0.0], [0.5, 0.1, 0.2, 0.3]]))
    assert two.shape == (2, 4) and two[1].tolist() == [0.1, 0.2, 0.3, 0.5]


def test_file_is_closed_on_exception(tmp_path):
    path = tmp_path / "crash.mcap"
    with pytest.raises(RuntimeError):
        record_demo_crash(path)
    log = read_log(path)
    assert log.truncated is None and log.end["status"] == "interrupted: RuntimeError"
    assert len(log.steps) == 30


def record_demo_crash(path):
    model = mujoco.MjModel.from_xml_string(TINY_XML)
    data = mujoco.MjData(model)
    with EpisodeRecorder(path, model, data, {"seed": 0}) as rec:
        for _ in range(30):
            mujoco.mj_step(model, data)
            rec.step(data)
        raise RuntimeError("boom")


CRASH_SCRIPT = """
import os, sys, mujoco
from pipelines.recording import EpisodeRecorder
from tests.pipelines.recording.test_episode_log import TINY_XML
m = mujoco.MjModel.from_xml_string(TINY_XML); d = mujoco.MjData(m)
rec = EpisodeRecorder(sys.argv[1], m, d, {"seed": 0})
for _ in range(40):
    mujoco.mj_step(m, d); rec.step(d)
sys.exit(3)  # never closed by the caller: atexit must finish the file
"""


def test_file_is_finished_at_exit_when_never_closed(tmp_path):
    path = tmp_path / "atexit.mcap"
    r = subprocess.run([sys.executable, "-c", CRASH_SCRIPT, str(path)], capture_output=True, text=True, timeout=60)
    assert r.returncode == 3, r.stderr
    log = read_log(path)
    assert log.truncated is None and len(log.steps) == 40
    assert log.end["status"] == "closed at interpreter exit"
