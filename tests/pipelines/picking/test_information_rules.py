"""What a planner may know (docs/protocol.md): a network planner gets the frame and plain numbers, never the
simulator; the privileged planners are the ceilings and check collisions in the simulator; every attempt is
counted for an object (real rounds in MuJoCo)."""

import dataclasses
import gc
import os
import subprocess
import sys

import mujoco
import numpy as np
import pytest

from pipelines.batch.stats import success_tables
from pipelines.picking import (
    CEILINGS,
    PLANNERS,
    GraspPose,
    PickingError,
    PlannerView,
    PlanResult,
    Round,
    RoundConfig,
    SimulatorWorld,
    is_privileged,
    make_planner,
)
from pipelines.picking.planners import OraclePlanner
from scenes.scene import Scene, SceneObject


class _Spy:
    """A planner of your own (no ``privileged`` attribute: a network planner) that keeps what it was given and
    proposes one grasp on an empty patch of table."""

    name = "spy"

    def __init__(self, at_xy, yaw=0.3):
        self.at_xy, self.yaw = np.asarray(at_xy, dtype=float), float(yaw)
        self.seen = []

    def plan(self, frame, world, rng):
        self.seen.append((frame, world))
        return PlanResult([GraspPose(np.array([*self.at_xy, 0.016]), self.yaw, 0.05, 1.0)])


class _OracleSpy(OraclePlanner):
    """A privileged planner of your own: it keeps what it was given."""

    name = "oracle-spy"

    def __init__(self):
        super().__init__()
        self.worlds = []

    def plan(self, frame, world, rng):
        self.worlds.append(world)
        return super().plan(frame, world, rng)


def _reachable(root, limit=10000):
    """Every object reachable from ``root`` through instance references (not through classes, modules or
    functions, which are code, not state)."""
    seen, todo, out = set(), [root], []
    skip = (type, type(sys), type(_reachable), type(len))
    while todo and len(out) < limit:
        obj = todo.pop()
        if id(obj) in seen or isinstance(obj, skip):
            continue
        seen.add(id(obj))
        out.append(obj)
        todo.extend(gc.get_referents(obj))
    return out


def test_a_network_planner_gets_the_frame_and_plain_numbers_never_the_simulator():
    spy = _Spy((0.62, 0.12))
    rnd = Round(RoundConfig(scene="single", planner="naive", seed=2, max_attempts=1), planner=spy)
    try:
        res = rnd.run()
    finally:
        rnd.close()
    [(frame, view)] = spy.seen
    assert isinstance(view, PlannerView) and frame.segmentation is None
    assert view.table_z_m == 0.0 and view.workspace_size_m == pytest.approx(0.30) and len(view.arm_q_rad) == 7
    for name in ("data", "model", "objects", "object_pose", "scene", "remaining"):
        assert not hasattr(view, name)
    with pytest.raises(dataclasses.FrozenInstanceError):
        view.scene = rnd.scene  # frozen: the round cannot hang anything on it by mistake
    leaked = [o for o in _reachable((frame, view))
              if isinstance(o, (mujoco.MjData, mujoco.MjModel, Scene, SceneObject, Round))]
    assert leaked == []
    assert any(isinstance(o, mujoco.MjData) for o in _reachable(rnd.scene))  # the walk would have found one
    assert res.collision_check == "observed" and res.ceiling is False


def test_the_privileged_planners_are_the_ceilings_and_check_in_the_simulator():
    assert set(CEILINGS) <= set(PLANNERS) and "ranet-lookahead" in CEILINGS
    assert is_privileged(OraclePlanner()) and not is_privileged(make_planner("naive"))
    for name in CEILINGS:  # built without a round's world (as evaluate does first, to check a checkpoint)
        assert is_privileged(make_planner(name))
    with pytest.raises(PickingError, match="privileged"):
        RoundConfig(planner="sim-oracle", collision_check="observed")
    with pytest.raises(PickingError, match="valid: observed, simulator"):
        RoundConfig(collision_check="ground-truth")
    spy = _OracleSpy()
    rnd = Round(RoundConfig(scene="single", planner="oracle", seed=2), planner=spy)
    try:
        res = rnd.run()
    finally:
        rnd.close()
    [world] = spy.worlds  # the round's own world and executor, passed at the call
    assert isinstance(world, SimulatorWorld) and world.scene is rnd.scene and world.executor is rnd.executor
    assert res.collision_check == "simulator" and res.ceiling is True and res.attempts[0].success
    assert (res.attempts[0].attribution, res.attempts[0].object) == ("held", "obj0")


@pytest.mark.parametrize("args, needle", [
    (["--planner", "oracle", "--collision-check", "observed"], "privileged"),
    (["--collision-check", "maybe"], "valid: observed, simulator"),
])
def test_a_bad_collision_check_exits_2_with_one_line(tmp_path, args, needle):
    env = {k: v for k, v in os.environ.items() if k not in ("DISPLAY", "WAYLAND_DISPLAY")}
    r = subprocess.run([sys.executable, "-m", "pipelines.evaluate", "--rounds", "1", "--out", str(tmp_path), *args],
                       capture_output=True, text=True, timeout=120, env=env)
    lines = r.stderr.strip().splitlines()
    assert r.returncode == 2 and len(lines) == 1 and needle in lines[0], r.stderr


def test_a_miss_is_counted_for_the_nearest_object_in_the_per_shape_table():
    rnd = Round(RoundConfig(scene="clutter", objects=2, planner="naive", seed=3, max_attempts=1), planner=_Spy((0, 0)))
    try:
        d = rnd.scene.data
        xy = {o.body_name: d.xpos[o.body_id][:2].copy() for o in rnd.scene.objects}
        near = rnd.scene.objects[0]
        away = xy[near.body_name] - xy[rnd.scene.objects[1].body_name]
        away /= np.linalg.norm(away)
        rnd.planner.at_xy = xy[near.body_name] + 0.08 * away  # beside it, on the far side, the jaws across
        rnd.planner.yaw = float(np.arctan2(away[0], -away[1]))
        res = rnd.run()
    finally:
        rnd.close()
    [att] = res.attempts
    assert not att.success and att.diagnosis == "off-object"
    assert (att.object, att.shape, att.attribution) == (near.body_name, near.spec.shape, "nearest")
    per_shape, _ = success_tables([res.to_dict()])
    assert per_shape[near.spec.shape]["attempts"] >= 1 and "unknown" not in per_shape


def test_a_network_planners_view_says_how_the_rounds_earlier_grasps_ended():
    spy = _Spy((0.62, 0.12))  # an empty patch of table: every grasp fails
    rnd = Round(RoundConfig(scene="single", planner="naive", seed=2, max_attempts=2), planner=spy)
    try:
        res = rnd.run()
    finally:
        rnd.close()
    assert not res.attempts[0].success  # (its repeat is then suppressed: the round's memory of failed grasps)
    assert [view.outcomes for _, view in spy.seen] == [(), (False,)]
