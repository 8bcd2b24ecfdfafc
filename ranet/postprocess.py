"""From network maps to grasps: Gaussian filtering and peak detection.

The angle is never filtered directly (it wraps at ±π/2): the cos 2θ and sin 2θ maps are filtered and the angle
is recovered with ``atan2``.
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np

from ranet.grasp import Grasp2D
from ranet.targets import angle_from_maps, decode_width


@dataclass(frozen=True)
class PostprocessConfig:
    sigma_quality: float = 8.0  # Gaussian σ [px] on the quality map
    sigma_angle: float = 2.0  # on the cos 2θ / sin 2θ maps
    sigma_width: float = 1.0  # on the width map
    min_distance: int = 10  # minimum distance between two peaks [px]
    threshold: float = 0.3  # minimum (filtered) quality of a peak
    jaw_ratio: float = 0.5  # jaw size of a detected grasp = jaw_ratio × opening width


class FilteredMaps:
    """Filtered maps at the network resolution (H, W): quality, angle [rad], opening width [px].

    Made by :func:`filter_maps`, the angle and width maps are computed when first read: finding grasps needs
    them only at the peaks (:meth:`angle_at`, :meth:`width_at`, the same Gaussian evaluated at those pixels),
    and only a log or a plot needs the whole maps (0.2-0.3 ms of the frame-to-grasps path otherwise)."""

    def __init__(self, quality: np.ndarray, angle: np.ndarray | None = None, width_px: np.ndarray | None = None,
                 *, raw: tuple[np.ndarray, np.ndarray, np.ndarray] | None = None,
                 config: PostprocessConfig | None = None) -> None:
        if (angle is None or width_px is None) and raw is None:
            raise ValueError("FilteredMaps needs the angle and width maps, or the raw maps to compute them from")
        self.quality = quality
        self._angle, self._width = angle, width_px
        self._raw, self._config = raw, config or PostprocessConfig()  # raw: (cos 2θ, sin 2θ, encoded width)

    @property
    def angle(self) -> np.ndarray:
        if self._angle is None:
            c, s, _ = self._raw
            sigma = self._config.sigma_angle
            self._angle = angle_from_maps(_smooth(c, sigma), _smooth(s, sigma)).astype(np.float32)
        return self._angle

    @property
    def width_px(self) -> np.ndarray:
        if self._width is None:
            self._width = decode_width(_smooth(self._raw[2], self._config.sigma_width))
        return self._width

    def angle_at(self, vs: np.ndarray, us: np.ndarray) -> np.ndarray:
        """Filtered angle [rad] at pixels (vs, us)."""
        if self._angle is not None:
            return self._angle[vs, us]
        c, s, _ = self._raw
        sigma = self._config.sigma_angle
        return angle_from_maps(_smooth_at(c, sigma, vs, us), _smooth_at(s, sigma, vs, us)).astype(np.float32)

    def width_at(self, vs: np.ndarray, us: np.ndarray) -> np.ndarray:
        """Filtered opening width [px] at pixels (vs, us)."""
        if self._width is not None:
            return self._width[vs, us]
        return decode_width(_smooth_at(self._raw[2], self._config.sigma_width, vs, us))


def _smooth(a: np.ndarray, sigma: float) -> np.ndarray:
    """Gaussian filter, edges replicated, the kernel cut at 4 σ (as ``scipy.ndimage.gaussian_filter`` with
    ``mode="nearest"``); OpenCV's separable filter is several times faster on these small maps."""
    a = np.ascontiguousarray(a, dtype=np.float32)
    if sigma <= 0:
        return a
    k = 2 * _radius(sigma) + 1
    return cv2.GaussianBlur(a, (k, k), sigma, sigmaY=sigma, borderType=cv2.BORDER_REPLICATE)


def _radius(sigma: float) -> int:
    """Kernel radius of :func:`_smooth`: cut at 4 σ, as scipy's ``gaussian_filter`` (``truncate=4``)."""
    return int(4.0 * sigma + 0.5)


def _gaussian_kernel(sigma: float) -> np.ndarray:
    """The 1-D kernel of :func:`_smooth` (radius int(4 σ + 0.5), normalised), float64."""
    r = _radius(sigma)
    k = np.exp(-0.5 * (np.arange(-r, r + 1) / sigma) ** 2)
    return k / k.sum()


def _smooth_at(a: np.ndarray, sigma: float, vs: np.ndarray, us: np.ndarray) -> np.ndarray:
    """:func:`_smooth` of ``a`` evaluated only at pixels (vs, us): the same kernel and replicated edges."""
    a = np.asarray(a, dtype=np.float32)
    vs, us = np.asarray(vs, np.intp), np.asarray(us, np.intp)
    if sigma <= 0:
        return a[vs, us]
    k = _gaussian_kernel(sigma)
    off = np.arange(len(k)) - len(k) // 2
    rows = np.clip(vs[:, None] + off[None, :], 0, a.shape[0] - 1)
    cols = np.clip(us[:, None] + off[None, :], 0, a.shape[1] - 1)
    windows = a[rows[:, :, None], cols[:, None, :]].astype(np.float64)  # (N, k, k)
    return np.einsum("nij,i,j->n", windows, k, k).astype(np.float32)


def filter_maps(quality: np.ndarray, cos2: np.ndarray, sin2: np.ndarray, width: np.ndarray,
                config: PostprocessConfig = PostprocessConfig()) -> FilteredMaps:
    """Filter (H, W) network maps (width still encoded) and decode angle and width (those two when first read:
    see :class:`FilteredMaps`)."""
    return FilteredMaps(_smooth(quality, config.sigma_quality), raw=(cos2, sin2, width), config=config)


def find_peaks(quality: np.ndarray, min_distance: int = 10, threshold: float = 0.3,
               max_peaks: int | None = None) -> list[tuple[int, int]]:
    """Local maxima ``(v, u)`` of ``quality`` ≥ ``threshold``, best first, at least ``min_distance`` apart."""
    size = 2 * min_distance + 1
    q = np.ascontiguousarray(quality, dtype=np.float32)
    # the maximum over a size x size window; pixels outside the map do not count (cf. ndimage.maximum_filter)
    window_max = cv2.dilate(q, np.ones((size, size), np.uint8), borderType=cv2.BORDER_CONSTANT,
                            borderValue=float(np.finfo(np.float32).min))
    candidates = q == window_max
    candidates &= q >= threshold
    pts = cv2.findNonZero(candidates.view(np.uint8))  # (u, v) points, row-major like np.nonzero, ~20x faster
    if pts is None:
        return []
    pts = pts.reshape(-1, 2)
    us, vs = pts[:, 0], pts[:, 1]
    order = np.argsort(-q[vs, us], kind="stable")
    peaks: list[tuple[int, int]] = []
    for i in order:
        v, u = int(vs[i]), int(us[i])
        if all((v - pv) ** 2 + (u - pu) ** 2 >= min_distance ** 2 for pv, pu in peaks):
            peaks.append((v, u))
            if max_peaks is not None and len(peaks) >= max_peaks:
                break
    return peaks


def grasps_from_maps(maps: FilteredMaps, config: PostprocessConfig = PostprocessConfig(),
                     max_grasps: int | None = 5) -> list[Grasp2D]:
    """Grasps at the peaks of the filtered quality map, best first, in map pixel coordinates."""
    peaks = find_peaks(maps.quality, config.min_distance, config.threshold, max_grasps)
    if not peaks:
        return []
    vs, us = np.array(peaks, dtype=np.intp).T
    angles, widths = maps.angle_at(vs, us), maps.width_at(vs, us)
    return [Grasp2D((float(u), float(v)), float(a), float(w), float(w) * config.jaw_ratio, float(maps.quality[v, u]))
            for (v, u), a, w in zip(peaks, angles, widths, strict=True)]


def detect_grasps(quality: np.ndarray, cos2: np.ndarray, sin2: np.ndarray, width: np.ndarray,
                  config: PostprocessConfig = PostprocessConfig(), max_grasps: int | None = 5) -> list[Grasp2D]:
    """Filter + peaks in one call."""
    return grasps_from_maps(filter_maps(quality, cos2, sin2, width, config), config, max_grasps)
