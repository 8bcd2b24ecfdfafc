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


@dataclass
class FilteredMaps:
    """Filtered maps at the network resolution (H, W): quality, angle [rad], opening width [px]."""

    quality: np.ndarray
    angle: np.ndarray
    width_px: np.ndarray


def _smooth(a: np.ndarray, sigma: float) -> np.ndarray:
    """Gaussian filter, edges replicated, the kernel cut at 4 σ (as ``scipy.ndimage.gaussian_filter`` with
    ``mode="nearest"``); OpenCV's separable filter is several times faster on these small maps."""
    a = np.ascontiguousarray(a, dtype=np.float32)
    if sigma <= 0:
        return a
    k = 2 * int(4.0 * sigma + 0.5) + 1
    return cv2.GaussianBlur(a, (k, k), sigma, sigmaY=sigma, borderType=cv2.BORDER_REPLICATE)


def filter_maps(quality: np.ndarray, cos2: np.ndarray, sin2: np.ndarray, width: np.ndarray,
                config: PostprocessConfig = PostprocessConfig()) -> FilteredMaps:
    """Filter (H, W) network maps (width still encoded) and decode angle and width."""
    q = _smooth(quality, config.sigma_quality)
    ang = angle_from_maps(_smooth(cos2, config.sigma_angle), _smooth(sin2, config.sigma_angle))
    return FilteredMaps(q, ang.astype(np.float32), decode_width(_smooth(width, config.sigma_width)))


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
    out = []
    for v, u in find_peaks(maps.quality, config.min_distance, config.threshold, max_grasps):
        width = float(maps.width_px[v, u])
        out.append(Grasp2D((float(u), float(v)), float(maps.angle[v, u]), width, width * config.jaw_ratio,
                           float(maps.quality[v, u])))
    return out


def detect_grasps(quality: np.ndarray, cos2: np.ndarray, sin2: np.ndarray, width: np.ndarray,
                  config: PostprocessConfig = PostprocessConfig(), max_grasps: int | None = 5) -> list[Grasp2D]:
    """Filter + peaks in one call."""
    return grasps_from_maps(filter_maps(quality, cos2, sin2, width, config), config, max_grasps)
