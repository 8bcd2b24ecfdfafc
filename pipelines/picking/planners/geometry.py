"""What the depth image says about the object under a grasp, in the few numbers a slip in the lift depends on.

A parallel gripper holds an object by friction at two pads. It slips when the object's weight, acting at its centre
of mass, turns it about the axis through the pads, and the torque grows with the weight and with how far the centre
lies from that axis, across the jaw; the pads resist it better the longer their contact along the jaw. From the depth
image alone: the object is the connected region of pixels above the table that holds the grasp centre, its volume
the sum of its heights times each pixel's footprint, its centre the volume-weighted centroid; the contacts are where
the object's run along the closing direction ends, and their length is the object's extent along the jaw there
(at most a pad's length). The calibrator (:mod:`ranet.calibrator`) reads these; nothing here reads the simulator.
"""

from __future__ import annotations

import math

import cv2
import numpy as np

from pipelines.picking.planners.ranet import ON_OBJECT_M
from scenes.camera import RgbdFrame, mask_extents, world_height_image
from scenes.scene import TABLE_TOP_Z

PAD_LENGTH_M = 0.018  # [m] a finger pad's length along the jaw: a contact is counted at most this long


def grasp_geometry(frame: RgbdFrame, depth: np.ndarray, grasps) -> list[dict]:
    """Per image grasp (u, v, angle, width_px): ``volume_m3`` of the object under it, ``offset_jaw_m`` /
    ``offset_closing_m`` from the grasp centre to the object's centre across / along the closing direction,
    ``torque_m4`` (their product with the volume: the weight's torque about the pads' axis, per unit density and
    g) and ``contact_m`` (the shorter of the two contacts along the jaw). Zeros for a centre off every object."""
    h = world_height_image(depth, frame.K, frame.T_world_cam) - TABLE_TOP_Z
    above = h > ON_OBJECT_M
    n, labels = cv2.connectedComponents(above.astype(np.uint8), connectivity=8)
    H, W = depth.shape
    fx, fy = float(frame.K[0, 0]), float(frame.K[1, 1])
    vol_px = np.where(above, h * (depth / fx) * (depth / fy), 0.0)  # [m^3] per pixel
    vv, uu = np.mgrid[0:H, 0:W]
    flat = labels.ravel()
    vol = np.bincount(flat, vol_px.ravel(), n)
    safe = np.maximum(vol, 1e-12)
    cu = np.bincount(flat, (vol_px * uu).ravel(), n) / safe
    cv = np.bincount(flat, (vol_px * vv).ravel(), n) / safe
    out = []
    for u, v, a, _w in grasps:
        ui, vi = min(max(int(round(u)), 0), W - 1), min(max(int(round(v)), 0), H - 1)
        lab = labels[vi, ui]
        if lab == 0:
            out.append({"volume_m3": 0.0, "offset_jaw_m": 0.0, "offset_closing_m": 0.0, "torque_m4": 0.0,
                        "contact_m": 0.0})
            continue
        m_per_px = max(float(depth[vi, ui]), 1e-3) / fx
        c = np.array([math.cos(a), -math.sin(a)])  # the closing direction in the image
        j = np.array([-c[1], c[0]])  # the jaw
        off = np.array([cu[lab] - u, cv[lab] - v])
        jaw_m, close_m = abs(float(off @ j)) * m_per_px, abs(float(off @ c)) * m_per_px
        lo_hi = mask_extents(above, float(u), float(v), np.array([c[0]]), np.array([c[1]]), 120)[0]
        pad_px = PAD_LENGTH_M / m_per_px
        contacts = []
        for t in (float(lo_hi[0]) - 1.0, -(float(lo_hi[1]) - 1.0)):  # 1 px inside each end of the run
            pu, pv = u + t * c[0], v + t * c[1]
            e = mask_extents(above, pu, pv, np.array([j[0]]), np.array([j[1]]), pad_px)[0]
            contacts.append(min(float(e[0]) + float(e[1]), pad_px) * m_per_px)
        out.append({"volume_m3": float(vol[lab]), "offset_jaw_m": jaw_m, "offset_closing_m": close_m,
                    "torque_m4": float(vol[lab]) * jaw_m, "contact_m": min(contacts)})
    return out
