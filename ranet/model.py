"""RANET: a grasp generative residual attention network, plus two baselines with the same interface.

Input: a (B, C, H, W) tensor (C = 1 depth, 3 RGB or 4 depth+RGB, see :mod:`ranet.data`), H and W multiples
of 8. Output: :class:`GraspMaps` of four (B, 1, H, W) maps:

- ``quality`` in [0, 1] (sigmoid): how good a grasp centred at that pixel is;
- ``cos`` and ``sin`` in [-1, 1] (tanh): cos 2θ and sin 2θ of the grasp angle θ;
- ``width`` in [0, 1] (sigmoid): the opening width divided by :data:`ranet.targets.WIDTH_SCALE_PX`.

RANET (``arch="ranet"``) is built from

- an encoder of residual modules (the first one's main path uses 7×7 and 5×5 kernels, its bypass a 3×3 conv;
  each module halves the resolution),
- a multi-atrous-convolution (MAC) bottleneck: four parallel branches with 1, 2, 3 and 4 atrous layers
  (kernels 3 and 1, dilation rates 1, 3, 5), ReLU, summed with the input features,
- decoder modules (upsample, concatenate the symmetric encoder features, conv) each followed by coordinate
  attention (CA, Hou et al. 2021),
- hypercolumn (HC) fusion: earlier decoder outputs bilinearly upsampled to full size and concatenated with the
  last attention output, then the four 1×1 heads.

``hc``, ``mac`` and ``ca`` switch those three parts off one by one (the part is removed, nothing replaces it).
"""

from __future__ import annotations

from dataclasses import asdict, dataclass, fields
from typing import NamedTuple

import torch
import torch.nn.functional as F
from torch import nn

from ranet import INPUT_SIZE
from ranet.errors import RanetError

ARCHS = ("ranet", "ggcnn2", "grconvnet")
IN_CHANNELS = (1, 3, 4)
MAX_BASE_WIDTH = 256  # parameters grow with its square: 24 is ~1 M, 256 ~110 M (0.4 GB)


@dataclass(frozen=True)
class RanetConfig:
    """Network configuration (stored in every checkpoint's ``config.json``)."""

    in_channels: int = 4  # 1: depth, 3: RGB, 4: depth + RGB
    base_width: int = 24  # channels of the first encoder module; doubles at each level (24: ≤ 17 ms bf16)
    hc: bool = True  # hypercolumn fusion
    mac: bool = True  # multi-atrous-convolution bottleneck
    ca: bool = True  # coordinate attention in the decoder
    arch: str = "ranet"  # "ranet", "ggcnn2" or "grconvnet"

    def __post_init__(self) -> None:
        if isinstance(self.in_channels, bool) or self.in_channels not in IN_CHANNELS:
            raise RanetError(f"in_channels must be one of {IN_CHANNELS}, got {self.in_channels!r}")
        if (isinstance(self.base_width, bool) or not isinstance(self.base_width, int)
                or not 4 <= self.base_width <= MAX_BASE_WIDTH):
            raise RanetError(f"base_width must be an integer in [4, {MAX_BASE_WIDTH}], got {self.base_width!r}")
        for name in ("hc", "mac", "ca"):
            if not isinstance(getattr(self, name), bool):
                raise RanetError(f"{name} must be true or false, got {getattr(self, name)!r}")
        if not isinstance(self.arch, str) or self.arch not in ARCHS:
            raise RanetError(f"unknown arch {self.arch!r}; choose one of {', '.join(ARCHS)}")

    def to_dict(self) -> dict:
        return asdict(self)

    @classmethod
    def from_dict(cls, data: dict) -> RanetConfig:
        if not isinstance(data, dict):
            raise RanetError(f"model config must be a JSON object, got {type(data).__name__}")
        known = {f.name for f in fields(cls)}
        unknown = sorted(set(data) - known)
        if unknown:
            raise RanetError(f"unknown model config keys {unknown}; valid keys: {sorted(known)}")
        return cls(**data)


class GraspMaps(NamedTuple):
    """The four output maps, each (B, 1, H, W)."""

    quality: torch.Tensor
    cos: torch.Tensor
    sin: torch.Tensor
    width: torch.Tensor


def conv_bn(cin: int, cout: int, k: int, stride: int = 1, dilation: int = 1, relu: bool = True) -> nn.Sequential:
    pad = dilation * (k - 1) // 2
    layers: list[nn.Module] = [
        nn.Conv2d(cin, cout, k, stride=stride, padding=pad, dilation=dilation, bias=False),
        nn.BatchNorm2d(cout),
    ]
    if relu:
        layers.append(nn.ReLU(inplace=True))
    return nn.Sequential(*layers)


class ResidualModule(nn.Module):
    """Two convs on the main path plus a conv bypass, summed, ReLU. ``stride`` 2 halves the resolution."""

    def __init__(self, cin: int, cout: int, kernels: tuple[int, int] = (3, 3), bypass_kernel: int = 1,
                 stride: int = 2) -> None:
        super().__init__()
        self.main = nn.Sequential(conv_bn(cin, cout, kernels[0], stride), conv_bn(cout, cout, kernels[1], relu=False))
        self.bypass = conv_bn(cin, cout, bypass_kernel, stride, relu=False)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return F.relu(self.main(x) + self.bypass(x))


class MultiAtrousConv(nn.Module):
    """Four parallel branches with 1, 2, 3, 4 atrous layers; ReLU of each, summed with the input.

    Branch 1: 3×3 d1. Branch 2: 3×3 d3 → 1×1. Branch 3: 3×3 d1 → 3×3 d3 → 1×1.
    Branch 4: 3×3 d1 → 3×3 d3 → 3×3 d5 → 1×1 (receptive fields 3, 7, 9, 19).
    """

    def __init__(self, c: int) -> None:
        super().__init__()

        def conv(k: int, d: int) -> nn.Conv2d:
            return nn.Conv2d(c, c, k, padding=d * (k - 1) // 2, dilation=d)

        self.branches = nn.ModuleList([
            nn.Sequential(conv(3, 1)),
            nn.Sequential(conv(3, 3), conv(1, 1)),
            nn.Sequential(conv(3, 1), conv(3, 3), conv(1, 1)),
            nn.Sequential(conv(3, 1), conv(3, 3), conv(3, 5), conv(1, 1)),
        ])

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        out = x
        for branch in self.branches:
            out = out + F.relu(branch(x))
        return out


class CoordinateAttention(nn.Module):
    """Coordinate attention (Hou, Zhou, Feng, CVPR 2021).

    Average-pool along W and along H, concatenate, shared 1×1 conv + BN + h-swish, split, one 1×1 conv +
    sigmoid per direction, multiply the input by both attention maps.
    """

    def __init__(self, c: int, reduction: int = 32) -> None:
        super().__init__()
        mid = max(8, c // reduction)
        self.shared = nn.Sequential(nn.Conv2d(c, mid, 1, bias=False), nn.BatchNorm2d(mid), nn.Hardswish())
        self.att_h = nn.Conv2d(mid, c, 1)
        self.att_w = nn.Conv2d(mid, c, 1)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        h, w = x.shape[-2:]
        # adaptive_avg_pool2d rather than mean(): ~50x faster on channels-last bf16 tensors on this CPU.
        pooled_h = F.adaptive_avg_pool2d(x, (h, 1))  # (B, C, H, 1)
        pooled_w = F.adaptive_avg_pool2d(x, (1, w)).transpose(2, 3)  # (B, C, W, 1)
        y = self.shared(torch.cat([pooled_h, pooled_w], dim=2))
        y_h, y_w = torch.split(y, [h, w], dim=2)
        a_h = torch.sigmoid(self.att_h(y_h))  # (B, C, H, 1)
        a_w = torch.sigmoid(self.att_w(y_w.transpose(2, 3)))  # (B, C, 1, W)
        return x * a_h * a_w


class DecoderModule(nn.Module):
    """×2 transposed-conv upsampling, optional skip concatenation, 3×3 conv, optional coordinate attention."""

    def __init__(self, cin: int, cskip: int, cout: int, ca: bool) -> None:
        super().__init__()
        self.up = nn.Sequential(nn.ConvTranspose2d(cin, cout, 4, stride=2, padding=1, bias=False),
                                nn.BatchNorm2d(cout), nn.ReLU(inplace=True))
        self.fuse = conv_bn(cout + cskip, cout, 3)
        self.ca = CoordinateAttention(cout) if ca else None

    def forward(self, x: torch.Tensor, skip: torch.Tensor | None = None) -> torch.Tensor:
        x = self.up(x)
        if skip is not None:
            x = torch.cat([x, skip], dim=1)
        x = self.fuse(x)
        return self.ca(x) if self.ca is not None else x


class Heads(nn.Module):
    """Four 1×1 heads: quality (sigmoid), cos 2θ and sin 2θ (tanh), width (sigmoid)."""

    def __init__(self, c: int) -> None:
        super().__init__()
        self.quality = nn.Conv2d(c, 1, 1)
        self.cos = nn.Conv2d(c, 1, 1)
        self.sin = nn.Conv2d(c, 1, 1)
        self.width = nn.Conv2d(c, 1, 1)

    def forward(self, x: torch.Tensor) -> GraspMaps:
        return GraspMaps(torch.sigmoid(self.quality(x)), torch.tanh(self.cos(x)), torch.tanh(self.sin(x)),
                         torch.sigmoid(self.width(x)))


class HypercolumnHeads(nn.Module):
    """Hypercolumn fusion (Eq. 4) followed by the four 1×1 heads, computed without the big concatenation.

    ``heads(cat[d1, up(d2), up(d3)])`` with 1×1 heads equals ``Σ_i up(W_i · d_i) + b`` because bilinear
    upsampling is linear, acts per channel and preserves constants. So each source gets its own 1×1 conv to
    the 4 head channels at its own resolution and only 4 channels are upsampled: the same function (and the
    same parameters as one 1×1 conv on the concatenation), ~10× less memory traffic at full resolution.
    """

    def __init__(self, channels: tuple[int, ...]) -> None:
        super().__init__()
        self.proj = nn.ModuleList([nn.Conv2d(c, 4, 1, bias=(i == 0)) for i, c in enumerate(channels)])

    def forward(self, feats: list[torch.Tensor]) -> GraspMaps:
        size = feats[0].shape[-2:]
        out = self.proj[0](feats[0])
        for proj, f in zip(self.proj[1:], feats[1:], strict=False):
            out = out + F.interpolate(proj(f), size=size, mode="bilinear", align_corners=False)
        q, c, s, w = torch.split(out, 1, dim=1)
        return GraspMaps(torch.sigmoid(q), torch.tanh(c), torch.tanh(s), torch.sigmoid(w))


def xavier_init(module: nn.Module) -> None:
    """Xavier-uniform weights and zero biases for every conv / linear layer; BN to identity."""
    for m in module.modules():
        if isinstance(m, (nn.Conv2d, nn.ConvTranspose2d, nn.Linear)):
            nn.init.xavier_uniform_(m.weight)
            if m.bias is not None:
                nn.init.zeros_(m.bias)
        elif isinstance(m, nn.BatchNorm2d):
            nn.init.ones_(m.weight)
            nn.init.zeros_(m.bias)


class Ranet(nn.Module):
    """RANET (see the module docstring). Three encoder levels: H/2, H/4, H/8."""

    def __init__(self, config: RanetConfig | None = None) -> None:
        super().__init__()
        self.config = config = config or RanetConfig()
        w = config.base_width
        self.enc1 = ResidualModule(config.in_channels, w, kernels=(7, 5), bypass_kernel=3)  # H/2
        self.enc2 = ResidualModule(w, 2 * w)  # H/4
        self.enc3 = ResidualModule(2 * w, 4 * w)  # H/8
        self.mac = MultiAtrousConv(4 * w) if config.mac else None
        self.dec3 = DecoderModule(4 * w, 2 * w, 2 * w, config.ca)  # H/4, skip enc2
        self.dec2 = DecoderModule(2 * w, w, w, config.ca)  # H/2, skip enc1
        self.dec1 = DecoderModule(w, 0, w, config.ca)  # H
        self.heads = HypercolumnHeads((w, w, 2 * w)) if config.hc else Heads(w)
        xavier_init(self)

    def forward(self, x: torch.Tensor) -> GraspMaps:
        e1 = self.enc1(x)
        e2 = self.enc2(e1)
        b = self.enc3(e2)
        if self.mac is not None:
            b = self.mac(b)
        d3 = self.dec3(b, e2)
        d2 = self.dec2(d3, e1)
        d1 = self.dec1(d2)
        if self.config.hc:  # hypercolumn: Eq. 4 of the paper
            return self.heads([d1, d2, d3])
        return self.heads(d1)


class GGCNN2(nn.Module):
    """GG-CNN2-like baseline (Morrison et al. 2019): plain convs, two poolings, dilated convs, bilinear up."""

    def __init__(self, config: RanetConfig) -> None:
        super().__init__()
        self.config = config
        w = max(4, config.base_width // 2)
        r = nn.ReLU(inplace=True)
        self.features = nn.Sequential(
            nn.Conv2d(config.in_channels, w, 11, padding=5), r,
            nn.Conv2d(w, w, 5, padding=2), r,
            nn.MaxPool2d(2),
            nn.Conv2d(w, w, 5, padding=2), r,
            nn.Conv2d(w, w, 5, padding=2), r,
            nn.MaxPool2d(2),
            nn.Conv2d(w, 2 * w, 5, padding=4, dilation=2), r,
            nn.Conv2d(2 * w, 2 * w, 5, padding=8, dilation=4), r,
            nn.Upsample(scale_factor=2, mode="bilinear", align_corners=False),
            nn.Conv2d(2 * w, w, 3, padding=1), r,
            nn.Upsample(scale_factor=2, mode="bilinear", align_corners=False),
            nn.Conv2d(w, w, 5, padding=2), r,
        )
        self.heads = Heads(w)
        xavier_init(self)

    def forward(self, x: torch.Tensor) -> GraspMaps:
        return self.heads(self.features(x))


class _Residual(nn.Module):
    def __init__(self, c: int) -> None:
        super().__init__()
        self.body = nn.Sequential(conv_bn(c, c, 3), conv_bn(c, c, 3, relu=False))

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return F.relu(x + self.body(x))


class GRConvNet(nn.Module):
    """GR-ConvNet-like baseline (Kumra et al. 2020): 9×9 conv, two stride-2 convs, 5 residual blocks, up-convs."""

    def __init__(self, config: RanetConfig) -> None:
        super().__init__()
        self.config = config
        w = config.base_width
        self.down = nn.Sequential(
            conv_bn(config.in_channels, w, 9),
            nn.Conv2d(w, 2 * w, 4, stride=2, padding=1, bias=False), nn.BatchNorm2d(2 * w), nn.ReLU(inplace=True),
            nn.Conv2d(2 * w, 4 * w, 4, stride=2, padding=1, bias=False), nn.BatchNorm2d(4 * w), nn.ReLU(inplace=True),
        )
        self.res = nn.Sequential(*[_Residual(4 * w) for _ in range(5)])
        self.up = nn.Sequential(
            nn.ConvTranspose2d(4 * w, 2 * w, 4, stride=2, padding=1, bias=False), nn.BatchNorm2d(2 * w),
            nn.ReLU(inplace=True),
            nn.ConvTranspose2d(2 * w, w, 4, stride=2, padding=1, bias=False), nn.BatchNorm2d(w),
            nn.ReLU(inplace=True),
            nn.Conv2d(w, w, 9, padding=4),
        )
        self.heads = Heads(w)
        xavier_init(self)

    def forward(self, x: torch.Tensor) -> GraspMaps:
        return self.heads(self.up(self.res(self.down(x))))


def build_model(config: RanetConfig) -> nn.Module:
    """The network named by ``config.arch`` (all share the :class:`GraspMaps` output)."""
    if config.arch == "ranet":
        return Ranet(config)
    if config.arch == "ggcnn2":
        return GGCNN2(config)
    return GRConvNet(config)


def count_parameters(model: nn.Module) -> int:
    return sum(p.numel() for p in model.parameters())


def count_flops(model: nn.Module, size: int = INPUT_SIZE) -> int:
    """FLOPs (2 × multiply-accumulates) of one forward pass at ``size``², batch 1, via FlopCounterMode."""
    from torch.utils.flop_counter import FlopCounterMode

    x = torch.zeros(1, model.config.in_channels, size, size)
    was_training = model.training
    model.eval()
    counter = FlopCounterMode(display=False)
    with torch.no_grad(), counter:
        model(x)
    model.train(was_training)
    return int(counter.get_total_flops())
