"""``GraspDetector``: RGB-D frame in, grasps (original image pixels) out.

``precision="auto"`` (the default) computes in bf16 where the CPU has native bf16 (AMX, AVX512-BF16:
:mod:`ranet.cpu`) and in fp32 elsewhere, with the fastest installed runtime of that precision; ``"bf16"`` forces
bf16 (channels-last under ``torch.autocast`` or OpenVINO bf16), ``"fp32"`` the torch fp32 reference. In all,
batch norms are folded into the convolutions. ``runtime`` names an inference engine (:mod:`ranet.runtimes`:
``torch_fp32``, ``torch_bf16``, ``onnxruntime``, ``openvino``, ``openvino_bf16``); without it
:func:`ranet.runtimes.choose_runtime` picks one and says why (``GraspDetector.choice``).
"""

from __future__ import annotations

import copy
import os
from dataclasses import dataclass

import numpy as np
import torch
from torch import nn
from torch.nn.utils.fusion import fuse_conv_bn_eval

from ranet.checkpoint import load_checkpoint
from ranet.cpu import PRECISION_CHOICES
from ranet.data import Normalization, base_transform, fill_depth, normalize, warp
from ranet.errors import RanetError
from ranet.grasp import Grasp2D
from ranet.postprocess import FilteredMaps, PostprocessConfig, filter_maps, grasps_from_maps
from ranet.runtimes import RuntimeChoice, TorchRuntime, choose_runtime, make_runtime

PRECISIONS = PRECISION_CHOICES


def fold_batchnorm(model: nn.Module) -> nn.Module:
    """Copy of ``model`` (eval) with every BatchNorm that directly follows a conv inside a Sequential folded
    into it (same function, fewer memory passes)."""
    model = copy.deepcopy(model).eval()
    for seq in [m for m in model.modules() if isinstance(m, nn.Sequential)]:
        names = list(seq._modules)
        for a, b in zip(names, names[1:], strict=False):
            conv, bn = seq._modules[a], seq._modules[b]
            if isinstance(conv, (nn.Conv2d, nn.ConvTranspose2d)) and isinstance(bn, nn.BatchNorm2d):
                seq._modules[a] = fuse_conv_bn_eval(conv, bn, transpose=isinstance(conv, nn.ConvTranspose2d))
                seq._modules[b] = nn.Identity()
    return model


@dataclass
class DetectorMaps:
    """Network output for one frame at the network resolution, plus the mapping back to the image."""

    raw: dict[str, np.ndarray]  # "quality", "cos", "sin", "width" (encoded), each (S, S)
    filtered: FilteredMaps  # quality, angle [rad], width [px at the network input]
    transform: np.ndarray  # 3×3: original image pixels → network input pixels


class GraspDetector:
    """Grasp detection on RGB-D frames.

    ``checkpoint_path_or_model``: a run folder, a ``.safetensors`` file, ``None`` (the default shipped
    checkpoint) or an ``nn.Module`` built by :func:`ranet.model.build_model` (then ``normalization`` applies).
    ``precision``: ``auto`` (bf16 only on CPUs with native bf16), ``bf16`` or ``fp32``; ``runtime``: one of
    :data:`ranet.runtimes.RUNTIMES` (default: :func:`ranet.runtimes.choose_runtime` for the precision; a named
    runtime decides the precision itself); ``num_threads``: the runtime's threads (default
    ``torch.get_num_threads()``). ``choice``: the runtime used, its precision and why.
    """

    def __init__(self, checkpoint_path_or_model: str | os.PathLike | nn.Module | None = None,
                 precision: str = "auto", device: str = "cpu",
                 postprocess: PostprocessConfig | None = None,
                 normalization: Normalization | None = None, runtime: str | None = None,
                 num_threads: int | None = None) -> None:
        if precision not in PRECISIONS:
            raise RanetError(f"unknown precision {precision!r}; choose one of {', '.join(PRECISIONS)}")
        if isinstance(checkpoint_path_or_model, nn.Module):
            model = checkpoint_path_or_model
            self.normalization = normalization or Normalization(
                input={1: "d", 3: "rgb", 4: "rgbd"}[model.config.in_channels])
        else:
            ckpt = load_checkpoint(checkpoint_path_or_model)
            model, self.normalization = ckpt.model, ckpt.normalization
        self.config = model.config
        self.device = torch.device(device)
        self.postprocess = postprocess or PostprocessConfig()
        self.choice = choose_runtime(precision, self.device) if runtime is None else None
        self.runtime = make_runtime(runtime or self.choice.name, model, self.normalization.size, num_threads,
                                    self.device)
        self.precision = self.runtime.precision
        if self.choice is None:
            self.choice = RuntimeChoice(self.runtime.name, self.precision, "asked for")
        self.model = self.runtime.model if isinstance(self.runtime, TorchRuntime) else fold_batchnorm(model)

    def _check(self, rgb: np.ndarray | None, depth: np.ndarray | None) -> tuple[int, int]:
        need_rgb = self.normalization.input in ("rgb", "rgbd")
        need_d = self.normalization.input in ("d", "rgbd")
        shape = None
        if need_d:
            depth = np.asarray(depth) if depth is not None else None
            if depth is None or depth.ndim != 2:
                raise RanetError(f"depth must be an (H, W) float array in metres, got shape "
                                 f"{None if depth is None else depth.shape}")
            shape = depth.shape
        if need_rgb:
            rgb = np.asarray(rgb) if rgb is not None else None
            if rgb is None or rgb.ndim != 3 or rgb.shape[2] != 3:
                raise RanetError(f"rgb must be an (H, W, 3) uint8 array, got shape "
                                 f"{None if rgb is None else rgb.shape}")
            if shape is not None and rgb.shape[:2] != shape:
                raise RanetError(f"rgb shape {rgb.shape} does not match depth shape {shape}")
            shape = rgb.shape[:2]
        return shape

    def input_tensor(self, rgb: np.ndarray | None, depth: np.ndarray | None) -> tuple[torch.Tensor, np.ndarray]:
        """(1, C, S, S) network input and the 3×3 original → input transform."""
        h, w = self._check(rgb, depth)
        size = self.normalization.size
        m = base_transform(h, w, size)
        rgb_a = np.zeros((h, w, 3), np.uint8) if rgb is None else np.ascontiguousarray(rgb, dtype=np.uint8)
        d_a = np.ones((h, w), np.float32) if depth is None else fill_depth(depth)
        rgb_w, d_w = warp(rgb_a, d_a, m, size)
        x = torch.from_numpy(normalize(rgb_w, d_w, self.normalization))[None].to(self.device)
        return x, m

    @torch.inference_mode()
    def forward(self, x: torch.Tensor) -> torch.Tensor:
        """(B, 4, S, S) float32 raw maps (quality, cos, sin, encoded width) for a batch of inputs."""
        return self.runtime(x)

    def predict_maps(self, rgb: np.ndarray | None, depth: np.ndarray | None) -> DetectorMaps:
        x, m = self.input_tensor(rgb, depth)
        out = self.forward(x)[0].cpu().numpy()
        raw = dict(zip(("quality", "cos", "sin", "width"), out, strict=False))
        return DetectorMaps(raw, filter_maps(raw["quality"], raw["cos"], raw["sin"], raw["width"],
                                             self.postprocess), m)

    def detect(self, rgb: np.ndarray | None, depth: np.ndarray | None, max_grasps: int = 5) -> list[Grasp2D]:
        """Grasps best first, in the original image's pixel coordinates."""
        maps = self.predict_maps(rgb, depth)
        return self.grasps_in_image(maps, max_grasps)

    def grasps_in_image(self, maps: DetectorMaps, max_grasps: int = 5,
                        postprocess: PostprocessConfig | None = None) -> list[Grasp2D]:
        """Grasps at the peaks of ``maps`` (with this detector's post-processing unless ``postprocess`` is given),
        best first, in the original image's pixel coordinates."""
        s = maps.transform[0, 0]
        ox, oy = maps.transform[0, 2], maps.transform[1, 2]
        return [g.scaled(1.0 / s, (-ox / s, -oy / s))
                for g in grasps_from_maps(maps.filtered, postprocess or self.postprocess, max_grasps)]
