"""ONNX export of a RANET checkpoint (or any :func:`ranet.model.build_model` network).

The exported graph is the detector's fp32 inference graph: batch norms folded into the convolutions (as
:class:`ranet.detector.GraspDetector` does), one input ``input`` of shape (B, C, S, S) float32 (normalised as
:mod:`ranet.data` does) and one output ``maps`` of shape (B, 4, S, S) float32: quality, cos 2θ, sin 2θ and
encoded width, the same raw maps as ``GraspDetector.forward``. The checkpoint's normalisation and model config
are stored as JSON in the model's metadata (``ranet.normalization``, ``ranet.model``) so a deployment can
pre-process without the checkpoint.

Image size: **dynamic by default** (``dynamic_size=True``: batch, height and width symbolic; height and width
must stay multiples of 8). A dynamic size costs nothing measurable in onnxruntime: at 224², fp32, CPU EP, one
thread, the shipped checkpoint, static and dynamic graphs interleaved in one process, the medians were 38.37 and
38.45 ms (96 runs each, minimum 36.96 vs 37.03 ms; measured on a 2-core machine busy with another job, so only
the ratio means anything). So the flexible graph is the default; ``dynamic_size=False`` fixes the input at
(1, C, S, S) for runtimes or tools that want static shapes.

Exporter: torch's TorchScript-based exporter (``dynamo=False``). Torch 2.13's ``torch.export``-based exporter
only emits opset >= 18 and its down-conversion to the default opset 17 gave an invalid graph here (a ``Split``
with an opset-18 attribute), it needs onnxscript, and it takes ~10x longer; the TorchScript path exports opsets
9..20. Its deprecation warning is silenced inside :func:`onnx_bytes` only.

Coordinate attention is exported with ``mean`` over a spatial axis (``ReduceMean``) instead of
``adaptive_avg_pool2d(x, (h, 1))``: the same function (pooling an h-row map to h rows averages each row), but
the adaptive pool cannot be exported with a symbolic size. With a fixed image size (``dynamic_size=False``, what
the inference runtimes compile) it is an ``AveragePool`` whose window is the whole row or column instead:
OpenVINO's ``ReduceMean`` over the height of a blocked-layout tensor cost 1.9 of the network's 7.3 ms (bf16,
2 threads, profiled per layer), its ``AveragePool`` a fraction of that.

The four output maps leave the graph as one tensor: the heads' four channels go through one elementwise
``sigmoid(k·x)·k + c`` (k = 1, c = 0 for quality and width; k = 2, c = -1 for cos and sin, since
tanh(x) = 2 sigmoid(2x) - 1) instead of a split, four activations and a concatenation (which OpenVINO ran as
reference f32 kernels: 0.55 ms). With a fixed size, the hypercolumn's bilinear upsampling of the 4-channel
projections is two constant matrix products (rows, columns), which OpenVINO runs on the matrix units. The same
function up to float rounding.
"""

from __future__ import annotations

import copy
import io
import json
import os
import warnings

import numpy as np
import torch
import torch.nn.functional as F
from torch import nn

from ranet import INPUT_SIZE
from ranet.data import Normalization
from ranet.errors import RanetError
from ranet.model import CoordinateAttention, Heads, HypercolumnHeads

DEFAULT_OPSET = 17
MIN_OPSET, MAX_OPSET = 11, 20  # TorchScript exporter's range (11: the oldest any current runtime loads)
INPUT_NAME = "input"
OUTPUT_NAME = "maps"
MAP_NAMES = ("quality", "cos", "sin", "width")


class _ExportCoordinateAttention(nn.Module):
    """:class:`ranet.model.CoordinateAttention` with its pooling written as means (exportable at any size), or
    as whole-row / whole-column average pools (``static``: the traced size is baked in); shares the original's
    layers."""

    def __init__(self, ca: CoordinateAttention, static: bool = False) -> None:
        super().__init__()
        self.shared, self.att_h, self.att_w = ca.shared, ca.att_h, ca.att_w
        self.static = static

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        h, w = x.shape[2], x.shape[3]
        if self.static:
            pooled_h = F.avg_pool2d(x, (1, int(w)))  # (B, C, H, 1)
            pooled_w = F.avg_pool2d(x, (int(h), 1)).transpose(2, 3)  # (B, C, W, 1)
        else:
            pooled_h = x.mean(dim=3, keepdim=True)
            pooled_w = x.mean(dim=2, keepdim=True).transpose(2, 3)
        y = self.shared(torch.cat([pooled_h, pooled_w], dim=2))
        a_h = torch.sigmoid(self.att_h(y[:, :, :h]))
        a_w = torch.sigmoid(self.att_w(y[:, :, h:].transpose(2, 3)))
        return x * a_h * a_w


# sigmoid(k x) k + c per map: quality and width sigmoid(x); cos and sin tanh(x) = 2 sigmoid(2x) - 1
_ACT_K = (1.0, 2.0, 2.0, 1.0)
_ACT_C = (0.0, -1.0, -1.0, 0.0)


def _activate(out: torch.Tensor) -> torch.Tensor:
    k = torch.tensor(_ACT_K, dtype=out.dtype).view(1, 4, 1, 1)
    c = torch.tensor(_ACT_C, dtype=out.dtype).view(1, 4, 1, 1)
    return torch.sigmoid(out * k) * k + c


class _ExportHeads(nn.Module):
    """:class:`ranet.model.Heads` as one 1×1 conv to the four channels and one elementwise activation: returns
    the (B, 4, H, W) maps."""

    def __init__(self, heads: Heads) -> None:
        super().__init__()
        convs = (heads.quality, heads.cos, heads.sin, heads.width)
        self.conv = nn.Conv2d(convs[0].in_channels, 4, 1)
        with torch.no_grad():
            self.conv.weight.copy_(torch.cat([c.weight for c in convs], dim=0))
            self.conv.bias.copy_(torch.cat([c.bias for c in convs], dim=0))

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return _activate(self.conv(x))


def bilinear_matrix(n_in: int, n_out: int) -> np.ndarray:
    """(n_out, n_in) float32 matrix of 1-D bilinear resizing as ``F.interpolate(..., mode="bilinear",
    align_corners=False)`` does it along one axis (source clamped at the edges)."""
    src = np.maximum((np.arange(n_out) + 0.5) * (n_in / n_out) - 0.5, 0.0)
    i0 = np.minimum(np.floor(src).astype(np.int64), n_in - 1)
    i1 = np.minimum(i0 + 1, n_in - 1)
    w1 = src - i0
    m = np.zeros((n_out, n_in), np.float64)
    np.add.at(m, (np.arange(n_out), i0), 1.0 - w1)
    np.add.at(m, (np.arange(n_out), i1), w1)
    return m.astype(np.float32)


class _ExportHypercolumnHeads(nn.Module):
    """:class:`ranet.model.HypercolumnHeads` with one elementwise activation: returns the (B, 4, H, W) maps.

    ``static``: the bilinear upsampling of the 4-channel projections as two constant matrix products per map
    (rows, then columns: bilinear resizing is separable), which OpenVINO runs on the matrix units (0.65 vs 1.0 ms
    for the two upsamplings and the sum, bf16, 2 threads)."""

    def __init__(self, heads: HypercolumnHeads, static: bool = False) -> None:
        super().__init__()
        self.proj = heads.proj
        self.static = static

    def forward(self, feats: list[torch.Tensor]) -> torch.Tensor:
        size = feats[0].shape[-2:]
        out = self.proj[0](feats[0])
        for proj, f in zip(self.proj[1:], feats[1:], strict=False):
            p = proj(f)
            if self.static:
                rows = torch.from_numpy(bilinear_matrix(int(p.shape[2]), int(size[0])))
                cols = torch.from_numpy(bilinear_matrix(int(p.shape[3]), int(size[1])).T.copy())
                out = out + torch.matmul(torch.matmul(rows, p), cols)
            else:
                out = out + F.interpolate(p, size=size, mode="bilinear", align_corners=False)
        return _activate(out)


class MapsNetwork(nn.Module):
    """The network with its four output maps as one tensor: (B, C, S, S) → (B, 4, S, S)."""

    def __init__(self, model: nn.Module) -> None:
        super().__init__()
        self.net = model
        self.config = model.config

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        out = self.net(x)
        return out if isinstance(out, torch.Tensor) else torch.cat(list(out), dim=1)


def exportable(model: nn.Module, static: bool = False) -> MapsNetwork:
    """Eval copy of ``model`` with batch norms folded, coordinate attention and heads in their exportable forms
    (``static``: for a fixed image size) and the maps as one tensor (the graph that is exported)."""
    from ranet.detector import fold_batchnorm

    model = fold_batchnorm(model)
    for module in list(model.modules()):
        for key, child in list(module._modules.items()):
            if isinstance(child, CoordinateAttention):
                module._modules[key] = _ExportCoordinateAttention(child, static)
            elif isinstance(child, HypercolumnHeads):
                module._modules[key] = _ExportHypercolumnHeads(child, static)
            elif isinstance(child, Heads):
                module._modules[key] = _ExportHeads(child)
    return MapsNetwork(model).eval()


def check_opset(opset: int) -> int:
    if not isinstance(opset, int) or isinstance(opset, bool) or not MIN_OPSET <= opset <= MAX_OPSET:
        raise RanetError(f"ONNX opset must be an integer from {MIN_OPSET} to {MAX_OPSET}, got {opset!r}")
    return opset


def onnx_bytes(model: nn.Module, size: int = INPUT_SIZE, opset: int = DEFAULT_OPSET, dynamic_size: bool = True,
               metadata: dict[str, str] | None = None, dynamic_batch: bool = False) -> bytes:
    """Serialised ONNX model of ``model`` (see the module docstring) for (1, C, ``size``, ``size``) inputs.

    ``dynamic_batch`` (with ``dynamic_size=False``): the image size fixed, the batch symbolic.
    ``metadata`` (string → string) is stored in the model's ``metadata_props`` (needs the ``onnx`` package)."""
    check_opset(opset)
    if not isinstance(size, int) or size < 8 or size % 8:
        raise RanetError(f"export size must be a positive multiple of 8, got {size!r}")
    onnx = _import_onnx()  # torch's exporter needs it
    net = exportable(model, static=not dynamic_size)
    x = torch.zeros(1, net.config.in_channels, size, size)
    axes = {0: "batch", 2: "height", 3: "width"} if dynamic_size else {0: "batch"}
    buf = io.BytesIO()
    with warnings.catch_warnings(), torch.inference_mode(False), torch.no_grad():
        warnings.filterwarnings("ignore", message=".*legacy TorchScript-based ONNX export.*")
        warnings.filterwarnings("ignore", message=".*feature will be removed.*")
        warnings.filterwarnings("ignore", category=torch.jit.TracerWarning)
        torch.onnx.export(net, (x,), buf, dynamo=False, opset_version=opset, input_names=[INPUT_NAME],
                          output_names=[OUTPUT_NAME], do_constant_folding=True,
                          dynamic_axes={INPUT_NAME: axes, OUTPUT_NAME: axes}
                          if dynamic_size or dynamic_batch else None)
    data = buf.getvalue()
    if metadata:
        proto = onnx.load_from_string(data)
        for key, value in metadata.items():
            proto.metadata_props.add(key=key, value=value)
        data = proto.SerializeToString()
    return data


def _import_onnx():
    try:
        import onnx
    except ImportError:
        raise RanetError("ONNX export needs the onnx package: pip install -e '.[onnx]'") from None
    return onnx


def export_onnx(checkpoint_or_model: str | os.PathLike | nn.Module | None, path: str | os.PathLike,
                opset: int = DEFAULT_OPSET, dynamic_size: bool = True,
                normalization: Normalization | None = None) -> str:
    """Write ``checkpoint_or_model`` as an ONNX model to ``path`` (atomically); return the path.

    ``checkpoint_or_model``: a run folder, a ``.safetensors`` file, ``None`` (the shipped checkpoint) or an
    ``nn.Module`` from :func:`ranet.model.build_model` (then ``normalization`` gives the input size and is stored,
    default :class:`ranet.data.Normalization` for its channels). The graph is checked with ``onnx.checker``.
    """
    from ranet.checkpoint import load_checkpoint

    if isinstance(checkpoint_or_model, nn.Module):
        model = checkpoint_or_model
        norm = normalization or Normalization(input={1: "d", 3: "rgb", 4: "rgbd"}[model.config.in_channels])
    else:
        ckpt = load_checkpoint(checkpoint_or_model)
        model, norm = ckpt.model, ckpt.normalization
    path = os.fspath(path)
    folder = os.path.dirname(os.path.abspath(path))
    if not os.path.isdir(folder):
        raise RanetError(f"cannot write {path!r}: folder {folder!r} does not exist")
    onnx = _import_onnx()
    meta = {"ranet.normalization": json.dumps(norm.to_dict()), "ranet.model": json.dumps(model.config.to_dict()),
            "ranet.outputs": ",".join(MAP_NAMES)}
    data = onnx_bytes(copy.deepcopy(model), norm.size, opset, dynamic_size, metadata=meta)
    try:
        onnx.checker.check_model(onnx.load_from_string(data))
    except onnx.checker.ValidationError as exc:  # a bug, not a user mistake: keep the traceback
        raise RuntimeError(f"the exported ONNX graph does not validate: {exc}") from exc
    tmp = path + ".tmp"
    try:
        with open(tmp, "wb") as f:
            f.write(data)
        os.replace(tmp, path)
    except OSError as exc:
        raise RanetError(f"cannot write {path!r}: {exc}") from None
    return path


def read_metadata(path: str | os.PathLike) -> dict[str, str]:
    """The ``metadata_props`` of an exported model (e.g. ``ranet.normalization``)."""
    onnx = _import_onnx()
    from google.protobuf.message import DecodeError

    try:
        proto = onnx.load(os.fspath(path), load_external_data=False)
    except (OSError, ValueError, DecodeError) as exc:
        raise RanetError(f"{os.fspath(path)!r} is not a readable ONNX model: {exc}") from None
    return {p.key: p.value for p in proto.metadata_props}
