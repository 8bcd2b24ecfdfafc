"""The grasp critic: P(a grasp holds) from the depth around it, seen in the grasp's own frame.

RANET's quality map is one number per pixel: it cannot tell two grasps at one centre apart when they differ only
in angle or opening, and on the loop's own peaks a failed trial and a held one often share their centre
(README, "The data engine"). The critic scores a *grasp* (u, v, angle, opening) instead, as Dex-Net's GQ-CNN does: a
:data:`CROP_PX` × :data:`CROP_PX` window of the depth image around the grasp centre, turned so that the closing
direction runs along the window's rows, its depth taken relative to the grasp's top (the nearest surface in a
7 × 7 window, the height the loop descends from), plus the two finger footprints as a second channel. It is
trained on every trial's outcome (the dataset's ``_grasps.txt`` held, ``_negatives.txt`` failed; where
``_held_fraction.txt`` counts moved re-tries, the share of the trials that held) and re-orders the network's
candidates in the planner (``--critic``).

No MuJoCo here: image arrays in, probabilities out. Weights: safetensors plus a JSON config.
"""

from __future__ import annotations

import json
import math
import os
from dataclasses import asdict, dataclass, field, replace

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
    rgb: bool = False  # three more channels: the colour image in the same window, less its mean (object edges)
    context_px: float = 0.0  # > 0: one more channel, the depth over a window this many image px wide (the same
    # samples, turn and top): the whole of a long object, so where the grasp sits against its extent; 0: none

    @property
    def px_per_sample(self) -> float:
        return self.span_px / self.crop_px

    @property
    def input_names(self) -> tuple[str, ...]:
        """The input channels in order (what :func:`ranet.critic_train.with_new_inputs` maps by)."""
        return (("depth", "fingers") + (("context",) if self.context_px > 0 else ())
                + (("red", "green", "blue") if self.rgb else ()))

    @property
    def in_channels(self) -> int:
        return len(self.input_names)

    def context_window(self) -> CriticConfig:
        """The geometry of the context channel: the depth channel's, over ``context_px``."""
        return replace(self, span_px=self.context_px, context_px=0.0, rgb=False)


RGB_CHANNELS = 3
RGB_SCALE = 0.25  # colour channels: (rgb / 255 - the window's mean colour) / this


def _window(u: float, v: float, a: float, cfg: CriticConfig) -> np.ndarray:
    """The affine map (2 × 3) from the critic's window (x: the closing direction (cos a, -sin a), y: the jaw) to
    the image, centred on (u, v)."""
    S, s = cfg.crop_px, cfg.px_per_sample
    c = (S - 1) / 2.0
    dcu, dcv = math.cos(a), -math.sin(a)  # closing direction in the image
    dju, djv = -dcv, dcu  # jaw direction
    return np.array([[s * dcu, s * dju, u - c * s * (dcu + dju)],
                     [s * dcv, s * djv, v - c * s * (dcv + djv)]], np.float64)


def _warp(img: np.ndarray, m: np.ndarray, S: int) -> np.ndarray:
    return cv2.warpAffine(img, m, (S, S), flags=cv2.INTER_LINEAR | cv2.WARP_INVERSE_MAP,
                          borderMode=cv2.BORDER_REPLICATE)


def grasp_crops(depth: np.ndarray, grasps: np.ndarray, cfg: CriticConfig = CriticConfig(),
                rgb: np.ndarray | None = None) -> np.ndarray:
    """The critic's input for each grasp ``(u, v, angle, width_px)`` (rows of ``grasps``) on ``depth``
    (H × W metres, holes filled): (N, C, S, S) float32. Channel 0: depth minus the grasp's top, over
    ``depth_scale_m``, clipped; the window's x axis is the closing direction (cos θ, -sin θ), its y axis the jaw.
    Channel 1: 1 on the two finger footprints at ± width / 2 along x, 0 elsewhere. With ``cfg.context_px``, the
    next channel: channel 0 over the wider window (:meth:`CriticConfig.context_window`). With ``cfg.rgb``, the last
    three: ``rgb`` (H × W × 3 uint8, needed then) in the same window, as :func:`rgb_crops` makes them."""
    depth = np.asarray(depth, np.float32)
    g = np.asarray(grasps, np.float64).reshape(-1, 4)
    if depth.ndim != 2:
        raise RanetError(f"depth must be H x W, got shape {depth.shape}")
    H, W = depth.shape
    S = cfg.crop_px
    out = np.empty((len(g), cfg.in_channels, S, S), np.float32)
    windows = [cfg] + ([cfg.context_window()] if cfg.context_px > 0 else [])
    r = TOP_WINDOW_PX // 2
    for i, (u, v, a) in enumerate(g[:, :3]):
        ui = int(np.clip(round(u), 0, W - 1))
        vi = int(np.clip(round(v), 0, H - 1))
        top = float(depth[max(vi - r, 0):vi + r + 1, max(ui - r, 0):ui + r + 1].min())
        for ch, wcfg in zip((0, 2), windows, strict=False):
            crop = _warp(depth, _window(u, v, a, wcfg), S)
            out[i, ch] = np.clip((crop - top) / cfg.depth_scale_m, -cfg.depth_clip, cfg.depth_clip)
    out[:, 1] = finger_channel(g[:, 3], cfg)
    if cfg.rgb:
        if rgb is None:
            raise RanetError("this critic reads colour (its config has rgb): score it with the RGB image too")
        if np.shape(rgb) != (H, W, 3):
            raise RanetError(f"rgb must be {H} x {W} x 3 like the depth, got shape {np.shape(rgb)}")
        out[:, -RGB_CHANNELS:] = rgb_channels(rgb_crops(rgb, g, cfg))
    return out


def rgb_crops(rgb: np.ndarray, grasps: np.ndarray, cfg: CriticConfig = CriticConfig()) -> np.ndarray:
    """The colour image ``rgb`` (H × W × 3 uint8) in each grasp's window: (N, 3, S, S) uint8 (stored compactly
    for training; :func:`rgb_channels` makes the network's channels of them)."""
    g = np.asarray(grasps, np.float64).reshape(-1, 4)
    img = np.ascontiguousarray(rgb, np.uint8)
    out = np.empty((len(g), RGB_CHANNELS, cfg.crop_px, cfg.crop_px), np.uint8)
    for i, (u, v, a) in enumerate(g[:, :3]):
        out[i] = _warp(img, _window(u, v, a, cfg), cfg.crop_px).transpose(2, 0, 1)
    return out


def rgb_channels(crops):
    """Colour windows (N, 3, S, S) uint8 (numpy or torch) → float32 channels: each window's colour less its mean
    colour, over :data:`RGB_SCALE`: the edges between objects, not the lighting."""
    if isinstance(crops, np.ndarray):
        x = crops.astype(np.float32) / 255.0
        return (x - x.mean(axis=(2, 3), keepdims=True)) / RGB_SCALE
    x = crops.float() / 255.0
    return (x - x.mean(dim=(2, 3), keepdim=True)) / RGB_SCALE


def finger_channel(width_px: np.ndarray, cfg: CriticConfig = CriticConfig()) -> np.ndarray:
    """(N, S, S) float32: 1 on the two finger footprints of openings ``width_px`` [image px], 0 elsewhere."""
    S = cfg.crop_px
    xs = (np.arange(S) - (S - 1) / 2.0) * cfg.px_per_sample  # image px along the closing direction
    w = np.asarray(width_px, np.float64).reshape(-1, 1)
    rows = (np.abs(np.abs(xs)[None, :] - 0.5 * w) <= 0.5 * cfg.finger_px).astype(np.float32)
    return np.repeat(rows[:, None, :], S, axis=1)


class GraspCritic(nn.Module):
    """A small CNN: crops (N, C, S, S) (C: ``cfg.in_channels``) → the logit of success. A 5 × 5 stride-2 stem to
    ``channels[0]``, then per further entry a 3 × 3 conv + batch norm + ReLU + 2 × 2 max-pool, then two linear
    layers."""

    def __init__(self, cfg: CriticConfig = CriticConfig()):
        super().__init__()
        self.cfg = cfg
        layers: list[nn.Module] = [nn.Conv2d(cfg.in_channels, cfg.channels[0], 5, stride=2, padding=2),
                                   nn.ReLU(inplace=True)]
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


ENSEMBLE_SEP = ","  # --critic a,b: an ensemble of critics, their logits averaged


def critic_members(spec: str) -> list[str]:
    """The critics of ``spec``: one folder or ``.safetensors``, or several joined by commas (an ensemble)."""
    parts = [p.strip() for p in str(spec).split(ENSEMBLE_SEP)]
    if not all(parts):
        raise RanetError(f"critic {spec!r}: an empty name in the list (give paths joined by '{ENSEMBLE_SEP}')")
    return parts


def critic_paths(path: str) -> tuple[str, str]:
    """(weights, config) of one critic given as its folder or its ``.safetensors``; RanetError when missing (an
    ensemble's members: :func:`critic_members`, all checked by :func:`check_critic`)."""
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
    """sha256 (hex) of a critic's weights file: what ties a result to the exact critic that ordered its grasps;
    an ensemble's are its members', joined by commas in their order."""
    import hashlib

    members = critic_members(path)
    if len(members) > 1:
        return ENSEMBLE_SEP.join(critic_sha256(m) for m in members)
    weights, _ = critic_paths(path)
    with open(weights, "rb") as f:
        return hashlib.sha256(f.read()).hexdigest()


def critic_config(path: str) -> CriticConfig:
    """The config saved beside one critic's weights (RanetError when missing or bad)."""
    _, cfg_path = critic_paths(path)
    try:
        with open(cfg_path) as f:
            raw = json.load(f)["critic"]
        return CriticConfig(**{**raw, "channels": tuple(raw["channels"])})
    except (OSError, ValueError, KeyError, TypeError) as exc:
        raise RanetError(f"bad critic config {cfg_path}: {exc}") from None


def _geometry(cfg: CriticConfig) -> dict:
    """What an ensemble's members must share: everything of the crop (the network's size may differ)."""
    return {k: v for k, v in asdict(cfg).items() if k not in ("channels", "hidden")}


def _check_geometries(cfgs: list[CriticConfig]) -> None:
    for other in cfgs[1:]:
        if _geometry(other) != _geometry(cfgs[0]):
            raise RanetError("the critics of an ensemble must share their crop geometry: "
                             f"{_geometry(cfgs[0])} vs {_geometry(other)}")


def check_critic(spec: str) -> None:
    """RanetError unless every critic of ``spec`` (one, or an ensemble) exists, has a good config, and the members
    share their crop geometry; reads the configs only (cheap: for checking flags)."""
    _check_geometries([critic_config(m) for m in critic_members(spec)])


def load_critic(path: str) -> GraspCritic:
    """The critic saved by :func:`save_critic` (folder or ``.safetensors``), in eval mode."""
    from safetensors import SafetensorError
    from safetensors.torch import load_file

    weights, _ = critic_paths(path)
    model = GraspCritic(critic_config(path))
    try:
        model.load_state_dict(load_file(weights))
    except (SafetensorError, RuntimeError, OSError) as exc:
        raise RanetError(f"bad critic weights {weights}: {str(exc).splitlines()[0]}") from None
    return model.eval()


class Critic:
    """Inference: ``score(depth, grasps)`` → P(success) of each grasp (u, v, angle, width_px).

    ``mirrors=True`` (the default) averages the logit over the crop and its three mirror images (along the
    closing direction, the jaw, both: the same grasp, as training augments it); on the held-out families' trials
    that ranks a little better (AUC 0.869 → 0.874 for a mid-training critic) at four times the (small) cost.

    ``path_or_model`` may name several critics joined by commas, or be a list of models: an ensemble, whose logits
    are averaged. Its members must share one geometry (:class:`CriticConfig`), so that one crop serves them all."""

    def __init__(self, path_or_model, mirrors: bool = True):
        if isinstance(path_or_model, (str, os.PathLike)):
            models = [load_critic(p) for p in critic_members(os.fspath(path_or_model))]
        elif isinstance(path_or_model, (list, tuple)):
            models = list(path_or_model)
        else:
            models = [path_or_model]
        if not models:
            raise RanetError("a critic ensemble needs at least one member")
        _check_geometries([m.cfg for m in models])
        self.models = [m.eval() for m in models]
        self.model = self.models[0]
        self.cfg = self.model.cfg
        self.mirrors = mirrors

    @torch.inference_mode()
    def score(self, depth: np.ndarray, grasps, rgb: np.ndarray | None = None) -> np.ndarray:
        """P(success) of each grasp; ``rgb`` (H × W × 3 uint8) is needed by a critic that reads colour."""
        g = np.asarray(grasps, np.float64).reshape(-1, 4)
        if not len(g):
            return np.zeros(0)
        return self.probabilities(torch.from_numpy(grasp_crops(depth, g, self.cfg, rgb)))

    @torch.inference_mode()
    def probabilities(self, crops: torch.Tensor) -> np.ndarray:
        """P(success) of crops (N, C, S, S) as :func:`grasp_crops` makes them (every member, every mirror)."""
        n = len(crops)
        x = torch.cat([crops, crops.flip(3), crops.flip(2), crops.flip((2, 3))]) if self.mirrors else crops
        logit = torch.stack([m.eval()(x).reshape(-1, n).mean(0) for m in self.models]).mean(0)
        return torch.sigmoid(logit).double().numpy()


@dataclass
class TrialSet:
    """Trialled grasps of a dataset: image index, (u, v, angle, width_px), held or not, and the images (the
    colour images only where they were added: a colour critic's training)."""

    depths: list[np.ndarray] = field(default_factory=list)
    names: list[str] = field(default_factory=list)
    image: list[int] = field(default_factory=list)
    grasps: list[tuple[float, float, float, float]] = field(default_factory=list)
    held: list[bool] = field(default_factory=list)
    rgbs: list[np.ndarray | None] = field(default_factory=list)
    target: list[float] = field(default_factory=list)  # what the critic learns: see :meth:`add`
    retried: list[bool] = field(default_factory=list)  # the target counts moved re-tries

    def add(self, name: str, depth: np.ndarray, positives, negatives, rgb: np.ndarray | None = None,
            held_fraction=None) -> None:
        """One image's labels. The target of a grasp is 1 (held) or 0 (failed); with ``held_fraction`` (a
        (held, tried) or None per row of positives then negatives, :attr:`ranet.data.Sample.held_fraction`), a
        re-tried grasp's target is the share of its trials that held, the label counting as one:
        (label + held) / (1 + tried)."""
        k = len(self.depths)
        self.depths.append(np.asarray(depth, np.float32))
        self.rgbs.append(None if rgb is None else np.asarray(rgb, np.uint8))
        self.names.append(name)
        rows = [(g, True) for g in positives] + [(g, False) for g in negatives]
        if held_fraction is not None and len(held_fraction) != len(rows):
            raise RanetError(f"{name}: {len(held_fraction)} re-try counts for {len(rows)} labels")
        for i, (g, ok) in enumerate(rows):
            self.image.append(k)
            self.grasps.append((float(g.center[0]), float(g.center[1]), float(g.angle), float(g.width_px)))
            self.held.append(ok)
            r = None if held_fraction is None else held_fraction[i]
            self.target.append(float(ok) if r is None else (float(ok) + r[0]) / (1.0 + r[1]))
            self.retried.append(r is not None)

    def depth_crops(self, cfg: CriticConfig, rows: np.ndarray | None = None) -> np.ndarray:
        """Channel 0 of the crops of ``rows`` (default: all) as float16 (N, S, S), image by image (the context
        channel: ``depth_crops(cfg.context_window())``)."""
        depth_only = replace(cfg, rgb=False, context_px=0.0)
        return self._by_image(lambda k, g: grasp_crops(self.depths[k], g, depth_only)[:, 0], rows,
                              (cfg.crop_px, cfg.crop_px), np.float16)

    def rgb_crops(self, cfg: CriticConfig, rows: np.ndarray | None = None) -> np.ndarray:
        """The colour windows of ``rows`` (default: all) as uint8 (N, 3, S, S); RanetError if an image has no
        colour."""
        def one(k, g):
            if self.rgbs[k] is None:
                raise RanetError(f"image {self.names[k]} was added without its colour image (a colour critic needs it)")
            return rgb_crops(self.rgbs[k], g, cfg)

        return self._by_image(one, rows, (RGB_CHANNELS, cfg.crop_px, cfg.crop_px), np.uint8)

    def _by_image(self, fn, rows, shape, dtype) -> np.ndarray:
        """``fn(image index, its grasps)`` for the grasps of ``rows`` grouped by image, back in ``rows``' order."""
        image = np.asarray(self.image)
        grasps = np.asarray(self.grasps, np.float64).reshape(-1, 4)
        rows = np.arange(len(image)) if rows is None else np.asarray(rows)
        out = np.empty((len(rows), *shape), dtype)
        order = np.argsort(image[rows], kind="stable")
        sorted_rows = rows[order]
        bounds = np.flatnonzero(np.diff(image[sorted_rows])) + 1
        for chunk, idx in zip(np.split(sorted_rows, bounds), np.split(order, bounds), strict=True):
            if len(chunk):
                out[idx] = fn(image[chunk[0]], grasps[chunk])
        return out


def rerank(critic: Critic, depth: np.ndarray, grasps, angle_steps: int = 12, rgb: np.ndarray | None = None) -> list:
    """The critic's order of ``grasps`` (:class:`ranet.grasp.Grasp2D`, e.g. the network's peaks), each also at
    every π / ``angle_steps`` turn about its centre: best first, ``quality`` = the critic's P(success)."""
    from ranet.grasp import wrap_angle

    cands = [replace(g, angle=wrap_angle(g.angle + k * math.pi / angle_steps)) for g in grasps
             for k in range(angle_steps)]
    if not cands:
        return []
    p = critic.score(depth, [(g.center[0], g.center[1], g.angle, g.width_px) for g in cands], rgb)
    return [replace(cands[i], quality=float(p[i])) for i in np.argsort(-p, kind="stable")]
