"""Tests for scenes.noise: the depth sensor noise models."""

from __future__ import annotations

import hashlib
import importlib

import numpy as np
import pytest

from scenes.errors import SceneError
from scenes.noise import DEPTH_NOISE, GAUSSIAN_SIGMA_M, apply_depth_noise, stereo_like_depth


def _steps() -> np.ndarray:
    """Table at 0.70 m with two boxes on it: flat areas and depth edges."""
    d = np.full((96, 128), 0.70, np.float32)
    d[20:60, 30:80] = 0.64
    d[70:90, 90:120] = 0.60
    return d


# sha256 of stereo_like_depth(_steps(), default_rng(seed)) and the generator's next random() afterwards, as
# computed by the original pipelines.make_dataset.stereo_like_depth (kept for when that one is gone).
_STEREO_GOLDEN = {
    0: ("5bf96a72e2b5b33f6beddf2047b34074c71080346ccee8c5b71ecc41e238af7a", 0.9223547741624788),
    1: ("4eb00ed2f734b93357288bb85a657fa465ca22b5682ee3c6ef937684fd2ff25c", 0.1772135227096766),
}


def test_models_are_listed():
    assert DEPTH_NOISE == ("none", "gaussian", "stereo")
    assert GAUSSIAN_SIGMA_M == 0.002


def test_none_is_an_exact_float32_copy():
    depth = _steps()
    out = apply_depth_noise(depth, "none", None)
    assert out.dtype == np.float32 and out is not depth and not np.shares_memory(out, depth)
    np.testing.assert_array_equal(out, depth)
    assert apply_depth_noise(depth.astype(np.float64), "none", None).dtype == np.float32


def test_gaussian_has_the_stated_std_and_zero_mean():
    depth = np.full((400, 400), 0.7, np.float32)
    out = apply_depth_noise(depth, "gaussian", np.random.default_rng(0))
    err = out.astype(np.float64) - 0.7
    assert out.dtype == np.float32 and out.shape == depth.shape
    # 160 000 samples: the std of the sample mean is 5 um, of the sample std about 0.2 %
    assert abs(err.mean()) < 3e-5
    assert err.std() == pytest.approx(GAUSSIAN_SIGMA_M, rel=0.01)
    out5 = apply_depth_noise(depth, "gaussian", np.random.default_rng(0), sigma_m=0.005)
    assert (out5.astype(np.float64) - 0.7).std() == pytest.approx(0.005, rel=0.01)


def test_gaussian_keeps_missing_pixels_and_is_repeatable():
    depth = _steps()
    depth[0, :10] = 0.0
    a = apply_depth_noise(depth, "gaussian", np.random.default_rng(3))
    b = apply_depth_noise(depth, "gaussian", np.random.default_rng(3))
    np.testing.assert_array_equal(a, b)
    assert np.all(a[0, :10] == 0.0) and np.all(a[1:] != depth[1:])


def test_stereo_has_holes_and_bounded_noise():
    depth = _steps()
    out = apply_depth_noise(depth, "stereo", np.random.default_rng(0))
    holes = out == 0
    assert 0.01 < holes.mean() < 0.5
    valid = ~holes
    assert np.abs(out[valid] - depth[valid]).max() < 0.01
    assert not np.array_equal(out[valid], depth[valid])
    # quantised to 1 mm
    np.testing.assert_allclose(out[valid] * 1000.0, np.round(out[valid] * 1000.0), atol=1e-3)


@pytest.mark.parametrize("seed", sorted(_STEREO_GOLDEN))
def test_stereo_is_bit_identical_to_the_original_model(seed):
    rng = np.random.default_rng(seed)
    out = stereo_like_depth(_steps(), rng)
    digest, next_random = _STEREO_GOLDEN[seed]
    assert hashlib.sha256(out.tobytes()).hexdigest() == digest
    assert rng.random() == next_random  # same sequence of generator calls
    np.testing.assert_array_equal(apply_depth_noise(_steps(), "stereo", np.random.default_rng(seed)), out)
    for module in ("pipelines.dataset.generate", "pipelines.make_dataset"):  # the original, while it exists
        try:
            original = importlib.import_module(module).stereo_like_depth
        except (ImportError, AttributeError):
            continue
        if original is not stereo_like_depth:
            for s in range(4):
                np.testing.assert_array_equal(original(_steps(), np.random.default_rng(s)),
                                              stereo_like_depth(_steps(), np.random.default_rng(s)))


@pytest.mark.parametrize("kind", DEPTH_NOISE)
def test_input_is_not_modified(kind):
    depth = _steps()
    before = depth.copy()
    apply_depth_noise(depth, kind, np.random.default_rng(0))
    np.testing.assert_array_equal(depth, before)


def test_bad_arguments_raise_scene_errors():
    with pytest.raises(SceneError, match="'kinect'.*none, gaussian, stereo"):
        apply_depth_noise(_steps(), "kinect", np.random.default_rng(0))
    with pytest.raises(SceneError, match="Generator"):
        apply_depth_noise(_steps(), "gaussian", 0)
    with pytest.raises(SceneError, match="sigma"):
        apply_depth_noise(_steps(), "gaussian", np.random.default_rng(0), sigma_m=-0.001)
