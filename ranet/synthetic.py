"""A small synthetic grasp dataset in the Jacquard layout, to prove that training learns something.

Each image: a table plane (depth ≈ 0.7 m, slightly tilted) with 1–2 boxes or elliptic cylinders lying on it
(2–5 cm high, random colours). Grasps: across each object's minor axis, centred along its major axis
(opening = minor size × 1.2–1.6, jaw = minor size / 2). Files ``<scene>_0_RGB.png``, ``_perfect_depth.tiff``,
``_stereo_depth.tiff`` (noise + holes), ``_mask.png``, ``_grasps.txt`` and ``index.json`` (object ids).
"""

from __future__ import annotations

import json
import math
import os

import cv2
import numpy as np

from ranet import INPUT_SIZE
from ranet.data import image_angle_to_jacquard
from ranet.grasp import wrap_angle


def _scene(rng: np.random.Generator, size: int) -> tuple[np.ndarray, np.ndarray, np.ndarray, list[str]]:
    vv, uu = np.mgrid[0:size, 0:size].astype(np.float32)
    depth = 0.7 + rng.uniform(-2e-4, 2e-4) * (uu - size / 2) + rng.uniform(-2e-4, 2e-4) * (vv - size / 2)
    table = rng.uniform(60, 200, size=3)
    rgb = np.clip(table + rng.normal(0, 6, (size, size, 3)), 0, 255)
    mask = np.zeros((size, size), np.uint8)
    lines = []
    for _k in range(int(rng.integers(1, 3))):
        for _ in range(20):  # place without overlap
            major = rng.uniform(0.22, 0.45) * size
            minor = rng.uniform(0.25, 0.55) * major
            minor = min(minor, 0.25 * size)
            phi = rng.uniform(-math.pi / 2, math.pi / 2)  # major-axis image angle (ccw on screen)
            c = rng.uniform(0.25 * size, 0.75 * size, size=2)
            ax = np.array([math.cos(phi), -math.sin(phi)])  # major-axis direction in (u, v)
            du, dv = uu - c[0], vv - c[1]
            a = du * ax[0] + dv * ax[1]
            b = -du * ax[1] + dv * ax[0]
            if rng.random() < 0.5:
                inside = (a / (major / 2)) ** 2 + (b / (minor / 2)) ** 2 <= 1
            else:
                inside = (np.abs(a) <= major / 2) & (np.abs(b) <= minor / 2)
            if not (inside & (mask > 0)).any():
                break
        height = rng.uniform(0.02, 0.05)
        depth[inside] -= height
        rgb[inside] = np.clip(rng.uniform(0, 255, size=3) + rng.normal(0, 6, (int(inside.sum()), 3)), 0, 255)
        mask[inside] = 255
        grasp_angle = wrap_angle(phi + math.pi / 2)
        for t in np.linspace(-0.3, 0.3, 5) * major:
            gu, gv = c + t * ax
            opening = minor * rng.uniform(1.2, 1.6)
            lines.append(f"{gu:.2f};{gv:.2f};{image_angle_to_jacquard(grasp_angle):.2f};{opening:.2f};"
                         f"{minor / 2:.2f}")
    return rgb.astype(np.uint8), depth.astype(np.float32), mask, lines


def write_synthetic_jacquard(out: str, n_images: int, seed: int = 0, size: int = INPUT_SIZE) -> str:
    """Write ``n_images`` scenes into ``out`` (Jacquard layout + index.json); return ``out``."""
    rng = np.random.default_rng(seed)
    os.makedirs(out, exist_ok=True)
    index = {}
    for i in range(n_images):
        name = f"syn{i:05d}"
        rgb, depth, mask, lines = _scene(rng, size)
        stem = os.path.join(out, f"{name}_0")
        cv2.imwrite(stem + "_RGB.png", cv2.cvtColor(rgb, cv2.COLOR_RGB2BGR))
        cv2.imwrite(stem + "_perfect_depth.tiff", depth)
        noisy = depth + rng.normal(0, 0.002, depth.shape).astype(np.float32)
        noisy[rng.random(depth.shape) < 0.02] = 0.0
        cv2.imwrite(stem + "_stereo_depth.tiff", noisy.astype(np.float32))
        cv2.imwrite(stem + "_mask.png", mask)
        with open(stem + "_grasps.txt", "w") as f:
            f.write("\n".join(lines) + "\n")
        index[name] = {"object_ids": [f"obj{i:05d}"]}
    with open(os.path.join(out, "index.json"), "w") as f:
        json.dump({"scenes": index}, f)
    return out
