"""Depth sensor noise models for rendered z-depth images.

Rendered depth is exact metric z-depth (float32 HxW, metres; see :mod:`scenes.camera`). The models here turn it
into what a real sensor would deliver; each takes its randomness from the ``numpy.random.Generator`` passed in
and never modifies its input.

- ``none``: an exact float32 copy.
- ``gaussian``: additive, independent, zero-mean Gaussian noise on z-depth with standard deviation
  :data:`GAUSSIAN_SIGMA_M` (2 mm) per pixel, the simple model of the VGN/GIGA evaluations. Missing pixels
  (depth <= 0 or not finite) stay as they are.
- ``stereo``: :func:`stereo_like_depth`, a stereo camera: depth-dependent noise, 1 mm quantisation, holes
  (missing = 0) at depth edges and in random blobs.
"""

from __future__ import annotations

import math

import numpy as np

from scenes.errors import SceneError

DEPTH_NOISE = ("none", "gaussian", "stereo")
"""Depth noise models :func:`apply_depth_noise` knows."""

GAUSSIAN_SIGMA_M = 0.002
"""[m] standard deviation of the additive per-pixel Gaussian noise of the ``gaussian`` model."""


def apply_depth_noise(depth: np.ndarray, kind: str, rng: np.random.Generator | None,
                      sigma_m: float = GAUSSIAN_SIGMA_M) -> np.ndarray:
    """A noisy float32 copy of the z-depth image ``depth`` [m] (HxW) under noise model ``kind``.

    Args:
        depth: metric z-depth [m], HxW; not modified.
        kind: one of :data:`DEPTH_NOISE`.
        rng: the source of every random number (may be ``None`` for ``"none"``).
        sigma_m: standard deviation [m] of the ``"gaussian"`` model.

    Raises:
        SceneError: unknown ``kind`` (the message lists the valid ones), negative ``sigma_m``, no generator.
    """
    if kind not in DEPTH_NOISE:
        raise SceneError(f"unknown depth noise {kind!r}; valid depth noise models: {', '.join(DEPTH_NOISE)}")
    depth = np.asarray(depth)
    if kind == "none":
        return depth.astype(np.float32, copy=True)
    if not isinstance(rng, np.random.Generator):
        raise SceneError(f"depth noise {kind!r} needs a numpy.random.Generator, got {type(rng).__name__}")
    if kind == "stereo":
        return stereo_like_depth(depth, rng)
    if not (isinstance(sigma_m, int | float) and math.isfinite(sigma_m) and sigma_m >= 0):
        raise SceneError(f"gaussian depth noise sigma must be a finite number >= 0 [m], got {sigma_m!r}")
    d = depth.astype(np.float64)
    noisy = d + rng.normal(0.0, 1.0, d.shape) * float(sigma_m)
    missing = ~(np.isfinite(d) & (d > 0))
    noisy[missing] = d[missing]
    return noisy.astype(np.float32)


def stereo_like_depth(depth: np.ndarray, rng: np.random.Generator) -> np.ndarray:
    """A depth image like a stereo sensor's: depth-dependent noise, 1 mm steps, holes at edges and blobs.

    Model (depth ``d`` in metres, HxW): per-pixel Gaussian noise of standard deviation
    ``0.6 mm + 1.2 mm/m^2 * d^2``, then rounding to 1 mm; holes at 60 % of the pixels within one pixel of a
    depth edge (gradient above 4 mm per pixel), and ``Poisson(3)`` elliptic blobs (semi-axes 2-8 px) of holes.
    Missing pixels are 0 (as in real sensors' output). Returns float32; ``depth`` is not modified.
    """
    import cv2

    d = depth.astype(np.float64)
    noisy = d + rng.normal(0.0, 1.0, d.shape) * (0.0006 + 0.0012 * d * d)
    noisy = np.round(noisy * 1000.0) / 1000.0
    gy, gx = np.gradient(d)
    edges = np.hypot(gx, gy) > 0.004
    edges = cv2.dilate(edges.astype(np.uint8), np.ones((3, 3), np.uint8)).astype(bool)
    holes = edges & (rng.random(d.shape) < 0.6)
    for _ in range(int(rng.poisson(3))):
        c = (int(rng.integers(0, d.shape[1])), int(rng.integers(0, d.shape[0])))
        axes = (int(rng.integers(2, 9)), int(rng.integers(2, 9)))
        blob = np.zeros(d.shape, np.uint8)
        cv2.ellipse(blob, c, axes, float(rng.uniform(0, 180)), 0, 360, 1, -1)
        holes |= blob.astype(bool)
    noisy[holes] = 0.0
    return noisy.astype(np.float32)
