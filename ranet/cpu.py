"""What this CPU computes natively, as the libraries see it: the one place that decides bf16 or fp32.

bf16 pays only where the CPU has bf16 arithmetic (AMX or AVX512-BF16): there oneDNN's bf16 convolutions are
2-4x faster than fp32. Elsewhere oneDNN *emulates* bf16 on AVX-512F (about 20x slower than native, and its
bf16 backward convolution aborts on such CPUs), so fp32 is both faster and the only safe training path.

The answer comes from the libraries, not from a list of CPU names: torch's own cpuinfo checks
(``torch.cpu._is_amx_tile_supported``, ``_is_avx512_bf16_supported``) say what the silicon has, and the ISA
ceiling that oneDNN obeys (``ONEDNN_MAX_CPU_ISA``, or its older name ``DNNL_MAX_CPU_ISA``) says what oneDNN
may use of it. ``ONEDNN_MAX_CPU_ISA=AVX512_CORE`` (or ``AVX2``) on an AMX machine therefore selects the kernels,
precision and runtime that a common AVX-512F (or AVX2) CPU gets — how the tests exercise both kinds of CPU.
"""

from __future__ import annotations

import functools
import os
import platform
from dataclasses import asdict, dataclass

import torch

PRECISION_CHOICES = ("auto", "bf16", "fp32")
"""``auto``: bf16 where :func:`native_bf16` (or on CUDA), fp32 elsewhere; ``bf16`` / ``fp32`` force one."""

# oneDNN ISA ceilings without bf16 arithmetic (oneDNN's names; AVX2_VNNI_2 converts bf16 but has no bf16 dot
# products). Any other ceiling (AVX512_CORE_BF16, AVX512_CORE_AMX, AVX10_*, ALL, DEFAULT) leaves bf16 as the
# CPU has it.
_NO_BF16_CEILINGS = ("SSE41", "AVX", "AVX2", "AVX2_VNNI", "AVX2_VNNI_2", "AVX512_CORE", "AVX512_CORE_VNNI")


@dataclass(frozen=True)
class CpuCapability:
    """What this CPU has and what oneDNN may use of it."""

    model: str  # CPU model name (/proc/cpuinfo), for the record only: never used to decide
    amx: bool  # AMX tiles (torch's cpuinfo)
    avx512_bf16: bool  # AVX512-BF16 (torch's cpuinfo)
    avx512: bool  # AVX-512F
    onednn_max_isa: str | None  # ONEDNN_MAX_CPU_ISA as set, None when unset
    native_bf16: bool  # bf16 runs natively: (AMX or AVX512-BF16) and the oneDNN ceiling allows it

    def as_dict(self) -> dict:
        return asdict(self)

    @property
    def kind(self) -> str:
        """A short name of the CPU kind for tables: ``amx``, ``avx512-bf16``, ``avx512`` or ``avx2-or-older``,
        after the oneDNN ceiling (so an AMX CPU under ``ONEDNN_MAX_CPU_ISA=AVX512_CORE`` is ``avx512``)."""
        if self.native_bf16:
            return "amx" if self.amx else "avx512-bf16"
        ceiling = (self.onednn_max_isa or "").upper()
        if self.avx512 and not (ceiling and ceiling.startswith(("SSE", "AVX2")) or ceiling == "AVX"):
            return "avx512"
        return "avx2-or-older"


def onednn_max_isa() -> str | None:
    """The ISA ceiling oneDNN obeys in this process (``ONEDNN_MAX_CPU_ISA`` / ``DNNL_MAX_CPU_ISA``), or None."""
    value = os.environ.get("ONEDNN_MAX_CPU_ISA") or os.environ.get("DNNL_MAX_CPU_ISA")
    return value.strip().upper() if value and value.strip() else None


def _cpu_model() -> str:
    try:
        with open("/proc/cpuinfo") as f:
            for line in f:
                if line.startswith("model name"):
                    return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or platform.machine()


def _flag(name: str) -> bool:
    check = getattr(torch.cpu, name, None)
    try:
        return bool(check()) if check is not None else False
    except RuntimeError:
        return False


@functools.cache
def _capability(ceiling: str | None) -> CpuCapability:
    amx, bf16 = _flag("_is_amx_tile_supported"), _flag("_is_avx512_bf16_supported")
    allowed = ceiling not in _NO_BF16_CEILINGS
    return CpuCapability(model=_cpu_model(), amx=amx, avx512_bf16=bf16, avx512=_flag("_is_avx512_supported"),
                         onednn_max_isa=ceiling, native_bf16=(amx or bf16) and allowed)


def cpu_capability() -> CpuCapability:
    """This CPU's bf16 capability under the oneDNN ceiling in force now."""
    return _capability(onednn_max_isa())


def native_bf16() -> bool:
    """Whether bf16 arithmetic runs natively here (AMX or AVX512-BF16, and oneDNN may use it)."""
    return cpu_capability().native_bf16


def _cuda_bf16(device: torch.device) -> bool:
    return device.type == "cuda" and torch.cuda.is_available() and torch.cuda.is_bf16_supported()


def resolve_precision(precision: str, device: str | torch.device = "cpu") -> tuple[str, str]:
    """(``bf16`` or ``fp32``, why) for a requested precision (:data:`PRECISION_CHOICES`) on ``device``."""
    from ranet.errors import RanetError

    if precision not in PRECISION_CHOICES:
        raise RanetError(f"unknown precision {precision!r}; choose one of {', '.join(PRECISION_CHOICES)}")
    if precision != "auto":
        return precision, "asked for"
    dev = torch.device(device)
    if dev.type != "cpu":
        return ("bf16", f"{dev.type} has bf16") if _cuda_bf16(dev) else ("fp32", f"{dev.type} without bf16")
    cap = cpu_capability()
    if cap.native_bf16:
        return "bf16", f"this CPU has native bf16 ({'AMX' if cap.amx else 'AVX512-BF16'})"
    if cap.amx or cap.avx512_bf16:
        return "fp32", f"ONEDNN_MAX_CPU_ISA={cap.onednn_max_isa} leaves oneDNN no native bf16 (emulated bf16 is slow)"
    return "fp32", "this CPU has no native bf16 (no AMX, no AVX512-BF16: bf16 would be emulated, ~20x slower)"
