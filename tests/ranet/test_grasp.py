import math

import numpy as np
import pytest

from ranet.errors import RanetError
from ranet.grasp import Grasp2D, angle_difference, grasp_match, rectangle_iou, wrap_angle


def square(cx, cy, half, rot=0.0):
    return Grasp2D((cx, cy), rot, 2 * half, 2 * half).rectangle()


def test_iou_identical_and_disjoint():
    a = square(10, 10, 2)
    assert rectangle_iou(a, a) == pytest.approx(1.0)
    assert rectangle_iou(a, square(30, 10, 2)) == 0.0


def test_iou_partial_overlaps():
    # 4×4 squares shifted by 2: intersection 8, union 24
    assert rectangle_iou(square(0, 0, 2), square(2, 0, 2)) == pytest.approx(1 / 3)
    # diagonal shift by (2, 2): intersection 4, union 28
    assert rectangle_iou(square(0, 0, 2), square(2, 2, 2)) == pytest.approx(4 / 28)
    # a square and itself rotated by 45°: regular octagon of inradius 1, area 8 (√2 − 1)
    octagon = 8 * (math.sqrt(2) - 1)
    iou = rectangle_iou(square(0, 0, 1), square(0, 0, 1, math.pi / 4))
    assert iou == pytest.approx(octagon / (8 - octagon))
    # a small rectangle inside a big one
    big = Grasp2D((0, 0), 0.3, 10, 10).rectangle()
    small = Grasp2D((0, 0), 0.3, 5, 2).rectangle()
    assert rectangle_iou(big, small) == pytest.approx(10 / 100)
    # corner order (cw vs ccw) does not matter
    assert rectangle_iou(square(0, 0, 2)[::-1], square(2, 0, 2)) == pytest.approx(1 / 3)


def test_iou_bad_shape():
    with pytest.raises(RanetError, match=r"\(3, 2\)"):
        rectangle_iou(np.zeros((3, 2)), np.zeros((4, 2)))


def test_rectangle_convention_and_roundtrip():
    g = Grasp2D((50, 40), math.radians(30), 20, 8)
    r = g.rectangle()
    du, dv = r[1] - r[0]
    assert du > 0 and dv < 0  # opening goes up-right on screen for a positive angle
    back = Grasp2D.from_rectangle(r)
    assert back.center == pytest.approx(g.center)
    assert back.angle == pytest.approx(g.angle)
    assert (back.width_px, back.jaw_px) == pytest.approx((20, 8))


def test_angle_wraparound():
    assert wrap_angle(math.pi / 2) == pytest.approx(math.pi / 2)
    assert wrap_angle(-math.pi / 2) == pytest.approx(math.pi / 2)
    assert wrap_angle(math.pi) == pytest.approx(0, abs=1e-12)
    assert angle_difference(math.radians(89), math.radians(-89)) == pytest.approx(math.radians(2))
    gt = Grasp2D((30, 30), math.radians(-88), 20, 10)
    assert grasp_match(Grasp2D((30, 30), math.radians(85), 20, 10), [gt])
    assert not grasp_match(Grasp2D((30, 30), math.radians(45), 20, 10), [gt])  # 47° apart
    assert not grasp_match(Grasp2D((80, 30), math.radians(-88), 20, 10), [gt])  # no overlap
    assert grasp_match(Grasp2D((80, 30), 0, 20, 10), [gt, Grasp2D((80, 31), 0.1, 22, 10)])
