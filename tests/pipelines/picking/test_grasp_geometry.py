"""The object under a grasp from the depth image: a box's volume, its centre, the contacts' length along the jaw."""

import math

import numpy as np

from pipelines.picking.planners.geometry import PAD_LENGTH_M, grasp_geometry
from scenes.camera import Camera, project
from scenes.objects import GeomPart, ObjectSpec
from scenes.scene import CAMERA_NAME, IMAGE_SIZE, build_scene


def _frame_of(spec):
    scene = build_scene("single", 0, objects=[spec])
    cam = Camera(scene.model, CAMERA_NAME, IMAGE_SIZE, IMAGE_SIZE)
    frame = cam.render(scene.data)
    cam.close()
    body = scene.objects[0].body_id
    return frame, scene.data.xpos[body].copy(), scene.data.xmat[body].reshape(3, 3)[:, 0].copy()


def test_a_bars_volume_centre_and_contacts_come_from_the_depth_image():
    # a 120 x 14 x 30 mm bar: its long side along the world x axis
    spec = ObjectSpec("bar", "box", (GeomPart("box", (0.06, 0.007, 0.015)),), 0.1, (0.5, 0.5, 0.5, 1.0))
    frame, centre, x_axis = _frame_of(spec)  # the bar's long axis in the world (the scene turns it)
    u0, v0 = project(centre[None, :], frame.K, frame.T_world_cam)[0]
    end = project((centre + 0.045 * x_axis)[None, :], frame.K, frame.T_world_cam)[0]
    axis = np.arctan2(-(end[1] - v0), end[0] - u0)  # the bar's long axis as an image angle (closing (cos, -sin))
    across = axis + math.pi / 2  # closing across the bar: the jaw runs along it
    mid, off_end, along = grasp_geometry(frame, frame.depth, [(u0, v0, across, 40.0), (*end, across, 40.0),
                                                              (u0, v0, axis, 40.0)])
    assert abs(mid["volume_m3"] - 0.12 * 0.014 * 0.03) < 0.25 * 0.12 * 0.014 * 0.03
    assert mid["offset_jaw_m"] < 0.004 and mid["offset_closing_m"] < 0.004
    assert abs(off_end["offset_jaw_m"] - 0.045) < 0.005 and off_end["offset_closing_m"] < 0.004
    assert abs(off_end["torque_m4"] - off_end["volume_m3"] * off_end["offset_jaw_m"]) < 1e-12
    assert off_end["torque_m4"] > 10 * mid["torque_m4"]
    assert abs(mid["contact_m"] - PAD_LENGTH_M) < 1e-9  # the bar is longer than a pad along the jaw
    assert abs(along["contact_m"] - 0.014) < 0.004  # closing along the bar: its 14 mm width is the contact
    [off] = grasp_geometry(frame, frame.depth, [(2.0, 2.0, 0.0, 40.0)])  # the corner of the image: the table
    assert off == {"volume_m3": 0.0, "offset_jaw_m": 0.0, "offset_closing_m": 0.0, "torque_m4": 0.0, "contact_m": 0.0}
