import math

import numpy as np
import pytest

from ranet.grasp import Grasp2D
from ranet.postprocess import PostprocessConfig, detect_grasps, find_peaks
from ranet.targets import decode_width, encode_width, make_targets


def planted(h=64, w=80, u=50, v=20, angle=0.5, width_px=30.0):
    vv, uu = np.mgrid[0:h, 0:w]
    q = np.exp(-((uu - u) ** 2 + (vv - v) ** 2) / (2 * 4.0 ** 2)).astype(np.float32)
    q += 0.4 * np.exp(-((uu - 10) ** 2 + (vv - 50) ** 2) / (2 * 4.0 ** 2))  # a weaker second peak
    cos = np.full((h, w), math.cos(2 * angle), np.float32)
    sin = np.full((h, w), math.sin(2 * angle), np.float32)
    width = np.full((h, w), encode_width(width_px), np.float32)
    return q, cos, sin, width


def test_planted_peak_comes_back_best_first():
    q, c, s, w = planted()
    cfg = PostprocessConfig(sigma_quality=2.0)
    grasps = detect_grasps(q, c, s, w, cfg, max_grasps=5)
    assert grasps[0].center == pytest.approx((50, 20), abs=1)
    assert grasps[0].angle == pytest.approx(0.5, abs=1e-3)
    assert grasps[0].width_px == pytest.approx(30, rel=1e-3)
    assert len(grasps) == 2 and grasps[1].center == pytest.approx((10, 50), abs=1)
    assert grasps[0].quality > grasps[1].quality


def test_threshold_and_min_distance():
    q = np.zeros((40, 40), np.float32)
    q[10, 10], q[10, 15], q[30, 30] = 0.9, 0.8, 0.2
    assert find_peaks(q, min_distance=10, threshold=0.3) == [(10, 10)]
    assert find_peaks(q, min_distance=3, threshold=0.1) == [(10, 10), (10, 15), (30, 30)]


def test_angle_filtering_handles_wraparound():
    q, _, _, w = planted()
    ang = np.where(np.arange(80)[None, :] % 2 == 0, math.pi / 2 - 0.02, -math.pi / 2 + 0.02) * np.ones((64, 1))
    g = detect_grasps(q, np.cos(2 * ang).astype(np.float32), np.sin(2 * ang).astype(np.float32), w,
                      PostprocessConfig(sigma_quality=2.0))[0]
    assert abs(abs(g.angle) - math.pi / 2) < 0.03  # averaging the raw angles would give ~0


def test_targets_and_width_roundtrip():
    assert decode_width(encode_width(42.0)) == pytest.approx(42.0)
    g = Grasp2D((30, 20), 0.4, 30, 10)
    t = make_targets([g], (48, 64))
    assert t.shape == (4, 48, 64)
    assert t[0, 20, 30] == 1 and t[0, 5, 5] == 0
    assert t[1, 20, 30] == pytest.approx(math.cos(0.8)) and t[2, 20, 30] == pytest.approx(math.sin(0.8))
    assert decode_width(t[3, 20, 30]) == pytest.approx(30, rel=1e-5)
    assert t[0].sum() < 30 * 10 / 2  # only the central third of the opening is labelled


@pytest.mark.parametrize("sigma", [1.0, 2.0, 8.0])
def test_smoothing_is_scipys_gaussian_with_nearest_edges(sigma):
    from scipy import ndimage

    from ranet.postprocess import _smooth

    q = planted(u=3, v=60)[0]  # a peak at the border: the edge handling matters
    noisy = q + np.random.default_rng(0).normal(0, 0.05, q.shape).astype(np.float32)
    for a in (q, noisy):
        np.testing.assert_allclose(_smooth(a, sigma), ndimage.gaussian_filter(a, sigma, mode="nearest"), atol=1e-6)


def test_peaks_are_scipys_local_maxima():
    from scipy import ndimage

    from ranet.postprocess import _smooth

    q = _smooth(np.random.default_rng(1).random((96, 80)).astype(np.float32), 2.0)
    for d in (3, 6, 10):
        ref = q == ndimage.maximum_filter(q, size=2 * d + 1, mode="constant", cval=-np.inf)
        vs, us = np.nonzero(ref)
        order = np.argsort(-q[vs, us], kind="stable")
        expect = []
        for i in order:  # greedy, best first, at least d apart
            if all((vs[i] - a) ** 2 + (us[i] - b) ** 2 >= d * d for a, b in expect):
                expect.append((int(vs[i]), int(us[i])))
        assert find_peaks(q, d, threshold=0.0) == expect


def test_angle_and_width_at_the_peaks_are_the_full_maps_there():
    from ranet.postprocess import filter_maps

    rng = np.random.default_rng(3)
    q, c, s, w = planted(u=2, v=62)  # peaks next to the border: the replicated edges matter
    c = c + rng.normal(0, 0.2, c.shape).astype(np.float32)
    s = s + rng.normal(0, 0.2, s.shape).astype(np.float32)
    w = w + rng.normal(0, 0.05, w.shape).astype(np.float32)
    lazy, full = filter_maps(q, c, s, w), filter_maps(q, c, s, w)
    vs, us = np.array([0, 62, 63, 20, 5]), np.array([0, 2, 79, 50, 40])
    a, b = lazy.angle_at(vs, us), lazy.width_at(vs, us)  # before any full map exists
    np.testing.assert_allclose(a, full.angle[vs, us], atol=1e-5)
    np.testing.assert_allclose(b, full.width_px[vs, us], atol=1e-3)
    np.testing.assert_array_equal(full.angle_at(vs, us), full.angle[vs, us])  # once computed, read from the map
    grasps = detect_grasps(q, c, s, w, PostprocessConfig(sigma_quality=2.0), max_grasps=3)
    ref = filter_maps(q, c, s, w, PostprocessConfig(sigma_quality=2.0))
    for g in grasps:
        u, v = int(g.center[0]), int(g.center[1])
        assert g.angle == pytest.approx(float(ref.angle[v, u]), abs=1e-5)
        assert g.width_px == pytest.approx(float(ref.width_px[v, u]), abs=1e-3)
