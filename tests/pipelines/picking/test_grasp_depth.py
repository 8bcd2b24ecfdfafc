"""The grasp depth: the pads reach the material just under a grasp's top (issue 25, round 6)."""

import mujoco
import numpy as np

from pipelines.picking.protocol import GRASP_DEPTH_M, MIN_TCP_Z_M, tcp_height_for
from robot.model import PAD_GEOMS, TCP_SITE, load_arm_spec


def test_the_pads_upper_edge_is_just_below_the_grasps_top_so_a_thin_raised_plate_is_between_them():
    model = load_arm_spec().compile()
    data = mujoco.MjData(model)
    mujoco.mj_forward(model, data)
    tcp = data.site(TCP_SITE).xpos
    # the arm points down at rest: the pads' extent along the tool axis (world z), relative to the TCP
    tops, bottoms = [], []
    for name in PAD_GEOMS:
        g = data.geom(name)
        half = np.abs(g.xmat.reshape(3, 3)) @ model.geom(name).size  # the box's half extents in the world
        tops.append(g.xpos[2] + half[2] - tcp[2])
        bottoms.append(g.xpos[2] - half[2] - tcp[2])
    top = 0.10  # a grasp's top [m], high enough that MIN_TCP_Z_M does not clip it
    z = tcp_height_for(top)
    assert z == top - GRASP_DEPTH_M > MIN_TCP_Z_M
    upper = z + min(tops)
    # a bracket's raised plate is 4-7 mm thick: the pads must start within 4 mm of the top to hold it
    assert top - 0.004 <= upper <= top, f"the pads start {1000 * (top - upper):.1f} mm below the top"
    assert z + max(bottoms) < top - 0.015  # and still reach well below it, for everything else
