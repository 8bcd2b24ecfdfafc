"""Ground-truth maps from grasp rectangles, and the one width normalisation used both ways.

The width map holds ``width_px / WIDTH_SCALE_PX`` clipped to [0, 1], where ``width_px`` is the opening in
network-input pixels. :func:`encode_width` and :func:`decode_width` are the only places that use the constant.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import cv2
import numpy as np

from ranet.grasp import Grasp2D

WIDTH_SCALE_PX = 150.0  # opening width [px at the network input] that maps to 1.0 in the width map
CENTER_FRACTION = 1.0 / 3.0  # part of the opening (around the centre) that is labelled as a grasp centre


def encode_width(width_px: np.ndarray | float) -> np.ndarray:
    """Opening width [px] → width-map value in [0, 1]."""
    return np.clip(np.asarray(width_px, dtype=np.float32) / WIDTH_SCALE_PX, 0.0, 1.0)


def decode_width(width_map: np.ndarray | float) -> np.ndarray:
    """Width-map value → opening width [px]."""
    return np.asarray(width_map, dtype=np.float32) * WIDTH_SCALE_PX


def make_targets(grasps: Sequence[Grasp2D], shape: tuple[int, int],
                 center_fraction: float = CENTER_FRACTION) -> np.ndarray:
    """(4, H, W) float32 maps: quality (0/1), cos 2θ, sin 2θ, encoded width.

    Each grasp labels the pixels of its rectangle shrunk to ``center_fraction`` of its opening width (the
    positions from which that grasp is still centred on the object); later grasps overwrite earlier ones.
    """
    h, w = shape
    index = np.zeros((h, w), dtype=np.int32)
    for i, g in enumerate(grasps):
        small = Grasp2D(g.center, g.angle, max(g.width_px * center_fraction, 1.0), max(g.jaw_px, 1.0))
        poly = np.round(small.rectangle()).astype(np.int32)
        cv2.fillPoly(index, [poly], color=i + 1)
    out = np.zeros((4, h, w), dtype=np.float32)
    out[1] = 1.0  # cos 2θ of θ = 0 where there is no grasp (does not matter: quality 0)
    if grasps:
        ang = np.array([g.angle for g in grasps], dtype=np.float64)
        table = np.stack([np.ones_like(ang), np.cos(2 * ang), np.sin(2 * ang),
                          encode_width(np.array([g.width_px for g in grasps]))], axis=1).astype(np.float32)
        mask = index > 0
        out[:, mask] = table[index[mask] - 1].T
    return out


def _footprint(grasps: Sequence[Grasp2D], shape: tuple[int, int], center_fraction: float) -> np.ndarray:
    """(H, W) bool: the pixels :func:`make_targets` labels for ``grasps``."""
    out = np.zeros(shape, dtype=np.uint8)
    for g in grasps:
        small = Grasp2D(g.center, g.angle, max(g.width_px * center_fraction, 1.0), max(g.jaw_px, 1.0))
        cv2.fillPoly(out, [np.round(small.rectangle()).astype(np.int32)], color=1)
    return out.astype(bool)


def quality_weights(grasps: Sequence[Grasp2D], negatives: Sequence[Grasp2D], shape: tuple[int, int],
                    negative_weight: float, center_fraction: float = CENTER_FRACTION) -> np.ndarray:
    """(H, W) float32 weights of the quality loss: ``negative_weight`` in the footprint of a failed trial
    (where the quality target is 0, as on any unlabelled pixel) unless a successful grasp labels the same pixel
    (the quality map is the best grasp's at a pixel: one that holds wins), 1 elsewhere."""
    w = np.ones(shape, dtype=np.float32)
    if negatives:
        neg = _footprint(negatives, shape, center_fraction) & ~_footprint(grasps, shape, center_fraction)
        w[neg] = negative_weight
    return w


def angle_from_maps(cos2: np.ndarray, sin2: np.ndarray) -> np.ndarray:
    """Grasp angle [rad] in (-π/2, π/2] from cos 2θ and sin 2θ maps."""
    ang = 0.5 * np.arctan2(sin2, cos2)
    return np.where(ang <= -math.pi / 2, ang + math.pi, ang)
