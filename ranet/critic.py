"""The grasp critic: P(a grasp holds) from the depth around it, seen in the grasp's own frame.

RANET's quality map is one number per pixel: it cannot tell two grasps at one centre apart when they differ only
in angle or opening, and on the loop's own peaks a failed trial and a held one often share their centre
(README, "The data engine"). The critic scores a *grasp* (u, v, angle, opening) instead, as Dex-Net's GQ-CNN does: a
:data:`CROP_PX` × :data:`CROP_PX` window of the depth image around the grasp centre, turned so that the closing
direction runs along the window's rows, its depth taken relative to the grasp's top (the nearest surface in a
7 × 7 window, the height the loop descends from), plus the two finger footprints as a second channel. It is
trained on every trial's outcome (the dataset's ``_grasps.txt`` held, ``_negatives.txt`` failed) and re-orders
the network's candidates in the planner (``--critic``).

No MuJoCo here: image arrays in, probabilities out. Weights: safetensors plus a JSON config.
"""

from __future__ import annotations

import json
import math
import os
from dataclasses import asdict, dataclass, field

import cv2
import numpy as np
import torch
from torch import nn

from ranet.errors import RanetError

CROP_PX = 48  # the critic's window, in samples
DEFAULT_CRITIC = os.path.join(os.path.dirname(os.path.abspath(__file__)), "weights", "critic.safetensors")
NO_CRITIC = "none"  # --critic none: the network's own order
TOP_WINDOW_PX = 7  # the grasp's top: the nearest surface in this window around the centre (as the planner's)


@dataclass(frozen=True)
class CriticConfig:
    """The critic's geometry and size (saved with its weights)."""

    crop_px: int = CROP_PX
    span_px: float = 72.0  # the window covers this many image pixels on each side
    depth_scale_m: float = 0.05  # relative depth is divided by this ...
    depth_clip: float = 2.0  # ... and clipped to ± this
    finger_px: float = 4.0  # the width of a finger footprint in the second channel [image px]
    channels: tuple[int, ...] = (16, 32, 64, 64)
    hidden: int = 128

    @property
    def px_per_sample(self) -> float:
        return self.span_px / self.crop_px


def grasp_crops(depth: np.ndarray, grasps: np.ndarray, cfg: CriticConfig = CriticConfig()) -> np.ndarray:
    """The critic's input for each grasp ``(u, v, angle, width_px)`` (rows of ``grasps``) on ``depth``
    (H × W metres, holes filled): (N, 2, S, S) float32. Channel 0: depth minus the grasp's top, over
    ``depth_scale_m``, clipped; the window's x axis is the closing direction (cos θ, -sin θ), its y axis the jaw.
    Channel 1: 1 on the two finger footprints at ± width / 2 along x, 0 elsewhere."""
    depth = np.asarray(depth, np.float32)
    g = np.asarray(grasps, np.float64).reshape(-1, 4)
    if depth.ndim != 2:
        raise RanetError(f"depth must be H x W, got shape {depth.shape}")
    H, W = depth.shape
    S, s = cfg.crop_px, cfg.px_per_sample
    c = (S - 1) / 2.0
    out = np.empty((len(g), 2, S, S), np.float32)
    r = TOP_WINDOW_PX // 2
    for i, (u, v, a) in enumerate(g[:, :3]):
        ui = int(np.clip(round(u), 0, W - 1))
        vi = int(np.clip(round(v), 0, H - 1))
        top = float(depth[max(vi - r, 0):vi + r + 1, max(ui - r, 0):ui + r + 1].min())
        dcu, dcv = math.cos(a), -math.sin(a)  # closing direction in the image
        dju, djv = -dcv, dcu  # jaw direction
        m = np.array([[s * dcu, s * dju, u - c * s * (dcu + dju)],
                      [s * dcv, s * djv, v - c * s * (dcv + djv)]], np.float64)
        crop = cv2.warpAffine(depth, m, (S, S), flags=cv2.INTER_LINEAR | cv2.WARP_INVERSE_MAP,
                              borderMode=cv2.BORDER_REPLICATE)
        out[i, 0] = np.clip((crop - top) / cfg.depth_scale_m, -cfg.depth_clip, cfg.depth_clip)
    out[:, 1] = finger_channel(g[:, 3], cfg)
    return out


def finger_channel(width_px: np.ndarray, cfg: CriticConfig = CriticConfig()) -> np.ndarray:
    """(N, S, S) float32: 1 on the two finger footprints of openings ``width_px`` [image px], 0 elsewhere."""
    S = cfg.crop_px
    xs = (np.arange(S) - (S - 1) / 2.0) * cfg.px_per_sample  # image px along the closing direction
    w = np.asarray(width_px, np.float64).reshape(-1, 1)
    rows = (np.abs(np.abs(xs)[None, :] - 0.5 * w) <= 0.5 * cfg.finger_px).astype(np.float32)
    return np.repeat(rows[:, None, :], S, axis=1)


class GraspCritic(nn.Module):
    """A small CNN: crops (N, 2, S, S) → the logit of success. A 5 × 5 stride-2 stem to ``channels[0]``, then
    per further entry a 3 × 3 conv + batch norm + ReLU + 2 × 2 max-pool, then two linear layers."""

    def __init__(self, cfg: CriticConfig = CriticConfig()):
        super().__init__()
        self.cfg = cfg
        layers: list[nn.Module] = [nn.Conv2d(2, cfg.channels[0], 5, stride=2, padding=2), nn.ReLU(inplace=True)]
        cin = cfg.channels[0]
        for cout in cfg.channels[1:]:
            layers += [nn.Conv2d(cin, cout, 3, padding=1, bias=False), nn.BatchNorm2d(cout), nn.ReLU(inplace=True),
                       nn.MaxPool2d(2)]
            cin = cout
        self.features = nn.Sequential(*layers)
        side = (cfg.crop_px // 2) // 2 ** (len(cfg.channels) - 1)
        self.head = nn.Sequential(nn.Flatten(), nn.Linear(cin * side * side, cfg.hidden), nn.ReLU(inplace=True),
                                  nn.Dropout(0.2), nn.Linear(cfg.hidden, 1))

    def forward(self, crops: torch.Tensor) -> torch.Tensor:
        return self.head(self.features(crops)).squeeze(1)


def save_critic(out_dir: str, model: GraspCritic, meta: dict) -> str:
    """``critic.safetensors`` + ``critic.json`` (config and ``meta``) in ``out_dir``; returns the weights path."""
    from safetensors.torch import save_file

    os.makedirs(out_dir, exist_ok=True)
    path = os.path.join(out_dir, "critic.safetensors")
    save_file({k: v.detach().cpu().contiguous() for k, v in model.state_dict().items()}, path)
    cfg = asdict(model.cfg)
    with open(os.path.join(out_dir, "critic.json"), "w") as f:
        json.dump({"critic": cfg, **meta}, f, indent=2)
    return path


def critic_paths(path: str) -> tuple[str, str]:
    """(weights, config) of a critic given as its folder or its ``.safetensors``; RanetError when missing."""
    if os.path.isdir(path):
        weights = os.path.join(path, "critic.safetensors")
    else:
        weights = path
    cfg = os.path.splitext(weights)[0] + ".json"
    for p in (weights, cfg):
        if not os.path.isfile(p):
            raise RanetError(f"critic {path!r}: {p} does not exist (expected a folder with critic.safetensors and "
                             "critic.json, or the .safetensors beside its .json)")
    return weights, cfg


def critic_sha256(path: str) -> str:
    """sha256 (hex) of a critic's weights file: what ties a result to the exact critic that ordered its grasps."""
    import hashlib

    weights, _ = critic_paths(path)
    with open(weights, "rb") as f:
        return hashlib.sha256(f.read()).hexdigest()


def load_critic(path: str) -> GraspCritic:
    """The critic saved by :func:`save_critic` (folder or ``.safetensors``), in eval mode."""
    from safetensors import SafetensorError
    from safetensors.torch import load_file

    weights, cfg_path = critic_paths(path)
    try:
        with open(cfg_path) as f:
            raw = json.load(f)["critic"]
        cfg = CriticConfig(**{**raw, "channels": tuple(raw["channels"])})
    except (OSError, ValueError, KeyError, TypeError) as exc:
        raise RanetError(f"bad critic config {cfg_path}: {exc}") from None
    model = GraspCritic(cfg)
    try:
        model.load_state_dict(load_file(weights))
    except (SafetensorError, RuntimeError, OSError) as exc:
        raise RanetError(f"bad critic weights {weights}: {str(exc).splitlines()[0]}") from None
    return model.eval()


class Critic:
    """Inference: ``score(depth, grasps)`` → P(success) of each grasp (u, v, angle, width_px).

    ``mirrors=True`` (the default) averages the logit over the crop and its three mirror images (along the
    closing direction, the jaw, both: the same grasp, as training augments it); on the held-out families' trials
    that ranks a little better (AUC 0.869 → 0.874 for a mid-training critic) at four times the (small) cost."""

    def __init__(self, path_or_model, mirrors: bool = True):
        self.model = load_critic(path_or_model) if isinstance(path_or_model, (str, os.PathLike)) else path_or_model
        self.model.eval()
        self.cfg = self.model.cfg
        self.mirrors = mirrors

    @torch.inference_mode()
    def score(self, depth: np.ndarray, grasps) -> np.ndarray:
        g = np.asarray(grasps, np.float64).reshape(-1, 4)
        if not len(g):
            return np.zeros(0)
        return self.probabilities(torch.from_numpy(grasp_crops(depth, g, self.cfg)))

    @torch.inference_mode()
    def probabilities(self, crops: torch.Tensor) -> np.ndarray:
        """P(success) of crops (N, 2, S, S) as :func:`grasp_crops` makes them."""
        self.model.eval()
        if not self.mirrors:
            return torch.sigmoid(self.model(crops)).double().numpy()
        n = len(crops)
        four = torch.cat([crops, crops.flip(3), crops.flip(2), crops.flip((2, 3))])
        logit = self.model(four).reshape(4, n).mean(0)
        return torch.sigmoid(logit).double().numpy()


@dataclass
class TrialSet:
    """Trialled grasps of a dataset: image index, (u, v, angle, width_px), held or not, and the images."""

    depths: list[np.ndarray] = field(default_factory=list)
    names: list[str] = field(default_factory=list)
    image: list[int] = field(default_factory=list)
    grasps: list[tuple[float, float, float, float]] = field(default_factory=list)
    held: list[bool] = field(default_factory=list)

    def add(self, name: str, depth: np.ndarray, positives, negatives) -> None:
        k = len(self.depths)
        self.depths.append(np.asarray(depth, np.float32))
        self.names.append(name)
        for gs, ok in ((positives, True), (negatives, False)):
            for g in gs:
                self.image.append(k)
                self.grasps.append((float(g.center[0]), float(g.center[1]), float(g.angle), float(g.width_px)))
                self.held.append(ok)

    def depth_crops(self, cfg: CriticConfig, rows: np.ndarray | None = None) -> np.ndarray:
        """Channel 0 of the crops of ``rows`` (default: all) as float16 (N, S, S), image by image."""
        image = np.asarray(self.image)
        grasps = np.asarray(self.grasps, np.float64).reshape(-1, 4)
        rows = np.arange(len(image)) if rows is None else np.asarray(rows)
        out = np.empty((len(rows), cfg.crop_px, cfg.crop_px), np.float16)
        order = np.argsort(image[rows], kind="stable")
        sorted_rows = rows[order]
        bounds = np.flatnonzero(np.diff(image[sorted_rows])) + 1
        for chunk, idx in zip(np.split(sorted_rows, bounds), np.split(order, bounds), strict=True):
            if len(chunk):
                out[idx] = grasp_crops(self.depths[image[chunk[0]]], grasps[chunk], cfg)[:, 0]
        return out


def rerank(critic: Critic, depth: np.ndarray, grasps, angle_steps: int = 12) -> list:
    """The critic's order of ``grasps`` (:class:`ranet.grasp.Grasp2D`, e.g. the network's peaks), each also at
    every π / ``angle_steps`` turn about its centre: best first, ``quality`` = the critic's P(success)."""
    from dataclasses import replace

    from ranet.grasp import wrap_angle

    cands = [replace(g, angle=wrap_angle(g.angle + k * math.pi / angle_steps)) for g in grasps
             for k in range(angle_steps)]
    if not cands:
        return []
    p = critic.score(depth, [(g.center[0], g.center[1], g.angle, g.width_px) for g in cands])
    return [replace(cands[i], quality=float(p[i])) for i in np.argsort(-p, kind="stable")]
