"""The executed grasp descends and lifts on the straight vertical line that the observed collision check sweeps
(real scene, IK, ruckig and MuJoCo physics; the tcp is read from the simulation at every step)."""

import numpy as np
import pytest

from pipelines.picking import GraspPose, Round, RoundConfig
from pipelines.picking.execute import new_timings
from pipelines.picking.protocol import LIFT_HEIGHT_M, PRE_GRASP_HEIGHT_M
from robot.model import TCP_SITE


@pytest.mark.parametrize("yaw", [0.0, 0.8, -1.2])
def test_descent_and_lift_stay_on_the_vertical_line(yaw):
    rnd = Round(RoundConfig(scene="single", seed=3, critic="none", collision_check="observed"))
    try:
        tcp = rnd.scene.model.site(TCP_SITE).id
        g = GraspPose(position=np.array([0.62, 0.15, 0.03]), yaw=yaw, width_m=0.05, quality=1.0)  # free table
        [(_, mo)] = list(rnd.executor.motions([g], rnd.arm.q(), collides=lambda *a: False))
        path = []
        rnd.executor.on_step = lambda data: path.append(data.site_xpos[tcp].copy())
        out = rnd.executor.execute(mo, new_timings())
    finally:
        rnd.close()
    assert not out.success  # nothing there to lift
    path = np.array(path)
    p0 = np.asarray(mo.grasp.position)
    at_pre = np.flatnonzero(np.linalg.norm(path - (p0 + [0, 0, PRE_GRASP_HEIGHT_M]), axis=1) < 5e-4)
    assert at_pre.size  # the arm reached the pre-grasp, then descended, closed and lifted
    line = path[at_pre[0]:]
    assert line[:, 2].min() == pytest.approx(p0[2], abs=1e-3)
    assert line[-1, 2] == pytest.approx(p0[2] + LIFT_HEIGHT_M, abs=2e-3)
    off = np.linalg.norm(line[:, :2] - p0[:2], axis=1)
    assert off.max() < 1e-3  # a joint-space move between the same ends bows 8-10 mm off this line
