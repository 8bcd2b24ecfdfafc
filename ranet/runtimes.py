"""Inference runtimes for :class:`ranet.detector.GraspDetector`: the same network, executed by different engines.

Every runtime is built from the BN-folded fp32 network and is called with a (B, C, S, S) float32 tensor (the
detector passes B = 1); it returns the (B, 4, S, S) float32 raw maps (quality, cos 2θ, sin 2θ, encoded width)
as a CPU tensor, exactly what ``GraspDetector.forward`` returns.

- ``torch_fp32``: eager PyTorch in fp32, the reference.
- ``torch_bf16``: eager PyTorch, channels-last under ``torch.autocast("cpu", torch.bfloat16)`` (the AMX units of
  recent Xeons).
- ``onnxruntime``: the graph exported by :mod:`ranet.export`, run by ONNX Runtime's CPU execution provider in
  fp32 (all graph optimisations on).
- ``openvino``: the same ONNX graph compiled by OpenVINO for the CPU with ``INFERENCE_PRECISION_HINT=f32``
  (OpenVINO would otherwise pick bf16 by itself on CPUs with AMX).
- ``openvino_bf16``: OpenVINO with ``INFERENCE_PRECISION_HINT=bf16``; only where the CPU has native bf16
  (:func:`ranet.cpu.native_bf16`, which obeys ``ONEDNN_MAX_CPU_ISA``) and OpenVINO reports bf16 support for it
  (``OPTIMIZATION_CAPABILITIES`` holds ``BF16``), else it is not available.

ONNX Runtime and OpenVINO are optional (extras ``onnx`` and ``openvino``); :func:`available_runtimes` lists
the ones that can run here and asking for a missing one raises :class:`RanetError` naming the extra.

Threads: each runtime uses ``num_threads`` threads, by default ``torch.get_num_threads()`` at construction (the
batch evaluator sets that to cores / workers in each worker, so two workers don't fight over the cores). Torch's
pool is per process, so the torch runtimes set ``torch.set_num_threads`` when ``num_threads`` is given. When
fewer threads than cores are used, OpenVINO's thread pinning is switched off, so that two processes don't both
pin to the same cores.
"""

from __future__ import annotations

import copy
import os
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
import torch
from torch import nn

from ranet import INPUT_SIZE
from ranet.cpu import native_bf16, resolve_precision
from ranet.errors import RanetError

RUNTIMES = ("torch_fp32", "torch_bf16", "onnxruntime", "openvino", "openvino_bf16")
FASTEST_FIRST = {"bf16": ("openvino_bf16", "torch_bf16"), "fp32": ("openvino", "onnxruntime", "torch_fp32")}
"""The runtimes of each precision, fastest first (``python -m pipelines.bench``, every installed runtime side by
side in one run; docs/bench.json holds the figures per CPU kind): with native bf16 (AMX) OpenVINO bf16 is about
2x torch bf16; in fp32 (a CPU without native bf16, or one under ``ONEDNN_MAX_CPU_ISA=AVX512_CORE``) OpenVINO
is about 2x ONNX Runtime and 2.5x torch. Each gives torch fp32's best grasp on the bench's rendered scenes."""
# runtime -> (module to import, what it is, the extra that installs it)
_NEEDS = {
    "onnxruntime": (("onnxruntime", "ONNX Runtime"), ("onnx", "the onnx package")),
    "openvino": (("openvino", "OpenVINO"), ("onnx", "the onnx package")),
    "openvino_bf16": (("openvino", "OpenVINO"), ("onnx", "the onnx package")),
}
_EXTRA = {"onnxruntime": "onnx", "openvino": "openvino", "openvino_bf16": "openvino"}


class Runtime:
    """One way to execute the network. ``runtime(x)`` → (B, 4, S, S) float32 maps for a (B, C, S, S) input."""

    name: str = ""
    precision: str = "fp32"  # "fp32" or "bf16": the arithmetic the runtime computes in
    num_threads: int = 1

    def __call__(self, x: torch.Tensor) -> torch.Tensor:
        raise NotImplementedError

    def __repr__(self) -> str:
        return f"{type(self).__name__}(name={self.name!r}, threads={self.num_threads})"


def _threads(num_threads: int | None) -> int:
    if num_threads is None:
        return torch.get_num_threads()
    if not isinstance(num_threads, int) or isinstance(num_threads, bool) or num_threads < 1:
        raise RanetError(f"num_threads must be a positive integer, got {num_threads!r}")
    return num_threads


def _as_numpy(x: torch.Tensor | np.ndarray) -> np.ndarray:
    if isinstance(x, torch.Tensor):
        x = x.detach().to("cpu", torch.float32).numpy()
    return np.ascontiguousarray(x, dtype=np.float32)


class TorchRuntime(Runtime):
    """Eager PyTorch; ``bf16``: channels-last under CPU autocast."""

    def __init__(self, model: nn.Module, bf16: bool, num_threads: int | None = None,
                 device: str | torch.device = "cpu") -> None:
        from ranet.detector import fold_batchnorm

        self.name = "torch_bf16" if bf16 else "torch_fp32"
        self.precision = "bf16" if bf16 else "fp32"
        if num_threads is not None:
            torch.set_num_threads(_threads(num_threads))
        self.num_threads = torch.get_num_threads()
        self.device = torch.device(device)
        model = fold_batchnorm(model).to(self.device)
        self.model = model.to(memory_format=torch.channels_last) if bf16 else model

    @torch.inference_mode()
    def __call__(self, x: torch.Tensor) -> torch.Tensor:
        x = torch.as_tensor(x).to(self.device)
        if self.precision == "bf16":
            x = x.contiguous(memory_format=torch.channels_last)
            with torch.autocast(self.device.type, dtype=torch.bfloat16):
                out = self.model(x)
        else:
            out = self.model(x)
        return torch.cat([t.float() for t in out], dim=1)


def runtime_onnx(model: nn.Module, size: int) -> bytes:
    """The graph the ONNX runtimes compile: the image size fixed at ``size``² (which lets coordinate attention
    pool with whole-row windows, see :mod:`ranet.export`), the batch symbolic. Inputs of another size go
    through the size-agnostic graph (:func:`_any_size_onnx`), exported when first needed."""
    from ranet.export import onnx_bytes

    return onnx_bytes(copy.deepcopy(model), size, dynamic_size=False, dynamic_batch=True)


def _any_size_onnx(model: nn.Module, size: int) -> bytes:
    from ranet.export import onnx_bytes

    return onnx_bytes(copy.deepcopy(model), size, dynamic_size=True)


def _static_size(onnx_model: bytes) -> int | None:
    """The fixed image side of an exported graph (None: symbolic)."""
    import onnx

    dims = onnx.load_from_string(onnx_model).graph.input[0].type.tensor_type.shape.dim
    return dims[2].dim_value if len(dims) == 4 and dims[2].HasField("dim_value") else None


class OrtRuntime(Runtime):
    """ONNX Runtime, CPU execution provider, fp32, sequential execution with ``num_threads`` intra-op threads."""

    name = "onnxruntime"

    def __init__(self, model: nn.Module, size: int, num_threads: int | None = None,
                 onnx_model: bytes | None = None) -> None:
        import onnxruntime as ort

        from ranet.export import INPUT_NAME, OUTPUT_NAME

        self.num_threads = _threads(num_threads)
        opts = ort.SessionOptions()
        opts.intra_op_num_threads = self.num_threads
        opts.inter_op_num_threads = 1
        opts.execution_mode = ort.ExecutionMode.ORT_SEQUENTIAL
        opts.graph_optimization_level = ort.GraphOptimizationLevel.ORT_ENABLE_ALL
        opts.log_severity_level = 3  # errors only
        data = onnx_model if onnx_model is not None else runtime_onnx(model, size)
        self._opts, self._model, self._size = opts, model, _static_size(data)
        self.session = ort.InferenceSession(data, opts, providers=["CPUExecutionProvider"])
        self._any_size = None  # the session for inputs of another size, made when first needed
        self._input, self._output = INPUT_NAME, OUTPUT_NAME

    def __call__(self, x: torch.Tensor) -> torch.Tensor:
        import onnxruntime as ort

        a = _as_numpy(x)
        session = self.session
        if self._size is not None and a.shape[2:] != (self._size, self._size):
            if self._any_size is None:
                self._any_size = ort.InferenceSession(_any_size_onnx(self._model, self._size), self._opts,
                                                      providers=["CPUExecutionProvider"])
            session = self._any_size
        return torch.from_numpy(session.run([self._output], {self._input: a})[0])


def openvino_supports_bf16() -> bool:
    """Whether OpenVINO reports bf16 support on this CPU (False where OpenVINO is not installed)."""
    try:
        import openvino as ov
    except ImportError:
        return False
    try:
        caps = ov.Core().get_property("CPU", "OPTIMIZATION_CAPABILITIES")
    except RuntimeError:
        return False
    return "BF16" in caps


class OpenVinoRuntime(Runtime):
    """OpenVINO on the CPU, latency hint, one stream, ``INFERENCE_PRECISION_HINT`` f32 or bf16.

    The ONNX graph has a symbolic size; it is compiled for each input shape it meets (one, for the detector)."""

    def __init__(self, model: nn.Module, size: int, bf16: bool, num_threads: int | None = None,
                 onnx_model: bytes | None = None) -> None:
        import openvino as ov

        self.name = "openvino_bf16" if bf16 else "openvino"
        self.precision = "bf16" if bf16 else "fp32"
        self.num_threads = _threads(num_threads)
        self._core = ov.Core()
        data = onnx_model if onnx_model is not None else runtime_onnx(model, size)
        self._model, self._size, self._net = self._core.read_model(data), _static_size(data), model
        self._any_size = None  # the size-agnostic graph, read when an input of another size first comes
        self._config = {"INFERENCE_PRECISION_HINT": "bf16" if bf16 else "f32",
                        "INFERENCE_NUM_THREADS": self.num_threads, "PERFORMANCE_HINT": "LATENCY",
                        "NUM_STREAMS": 1, "ENABLE_CPU_PINNING": self.num_threads >= (os.cpu_count() or 1)}
        self._requests: dict[tuple[int, ...], object] = {}
        self._request((1, self._model.inputs[0].get_partial_shape()[1].get_length(), size, size))

    def _request(self, shape: tuple[int, ...]):
        req = self._requests.get(shape)
        if req is None:
            graph = self._model
            if self._size is not None and tuple(shape[2:]) != (self._size, self._size):
                if self._any_size is None:
                    self._any_size = self._core.read_model(_any_size_onnx(self._net, self._size))
                graph = self._any_size
            m = graph.clone()
            m.reshape({0: list(shape)})
            req = self._core.compile_model(m, "CPU", self._config).create_infer_request()
            self._requests[shape] = req
        return req

    def __call__(self, x: torch.Tensor) -> torch.Tensor:
        a = _as_numpy(x)
        out = self._request(tuple(a.shape)).infer({0: a}, share_inputs=True)[0]
        return torch.from_numpy(np.array(out, dtype=np.float32, copy=True))


def _missing(name: str) -> str | None:
    """Why runtime ``name`` cannot run here (None: it can)."""
    import importlib.util

    for module, what in _NEEDS.get(name, ()):
        if importlib.util.find_spec(module) is None:
            return f"runtime {name!r} needs {what}: pip install -e '.[{_EXTRA[name]}]'"
    if name == "openvino_bf16" and not (native_bf16() and openvino_supports_bf16()):
        return ("runtime 'openvino_bf16' needs a CPU with native bf16 on which OpenVINO supports bf16 (see "
                f"ranet.cpu: {resolve_precision('auto')[1]}); use 'openvino'")
    return None


def check_runtime(name: str) -> str:
    """``name`` if it is a known runtime that can run here, else :class:`RanetError` saying why."""
    if name not in RUNTIMES:
        raise RanetError(f"unknown runtime {name!r}; choose one of {', '.join(RUNTIMES)}")
    why = _missing(name)
    if why:
        raise RanetError(why)
    return name


@dataclass(frozen=True)
class RuntimeChoice:
    """The runtime a detector uses when none is named, its precision, and why (one line for start-up)."""

    name: str
    precision: str  # "bf16" or "fp32"
    why: str

    def line(self) -> str:
        return f"inference: runtime {self.name} ({self.precision}): {self.why}"


def choose_runtime(precision: str = "auto", device: str | torch.device = "cpu") -> RuntimeChoice:
    """The runtime for ``precision`` (:data:`ranet.cpu.PRECISION_CHOICES`) on ``device`` when none is named.

    ``auto``: bf16 only where the CPU has native bf16 (:func:`ranet.cpu.native_bf16`), fp32 elsewhere, then the
    fastest installed runtime of that precision (:data:`FASTEST_FIRST`). ``bf16``: the fastest installed bf16
    runtime, even where bf16 is emulated. ``fp32``: ``torch_fp32``, the reference every runtime is checked
    against. Devices other than the CPU run torch."""
    resolved, why = resolve_precision(precision, device)
    if torch.device(device).type != "cpu":
        return RuntimeChoice(f"torch_{resolved}", resolved, why)
    if precision == "fp32":
        return RuntimeChoice("torch_fp32", "fp32", "fp32 asked for: torch fp32, the reference")
    ranked = FASTEST_FIRST[resolved]
    name = next((n for n in ranked if _missing(n) is None), f"torch_{resolved}")
    skipped = list(ranked[:ranked.index(name)])
    more = f"; {', '.join(skipped)} not available here" if skipped else ""
    return RuntimeChoice(name, resolved, f"{why}; the fastest installed {resolved} runtime{more}")


def default_runtime(precision: str = "auto", device: str | torch.device = "cpu") -> str:
    """The name of :func:`choose_runtime`'s runtime."""
    return choose_runtime(precision, device).name


def available_runtimes() -> tuple[str, ...]:
    """The runtimes that can run on this machine with the installed packages, in :data:`RUNTIMES` order."""
    return tuple(name for name in RUNTIMES if _missing(name) is None)


def make_runtime(name: str, model: nn.Module, size: int = INPUT_SIZE, num_threads: int | None = None,
                 device: str | torch.device = "cpu", onnx_model: bytes | None = None) -> Runtime:
    """Runtime ``name`` for ``model`` (any :func:`ranet.model.build_model` network; batch norms are folded here)
    at input size ``size``² (ONNX runtimes compile for it up front).

    ``onnx_model``: an already exported graph (:func:`ranet.export.onnx_bytes`) to reuse instead of exporting
    ``model`` again. Non-torch runtimes run on the CPU only.
    """
    check_runtime(name)
    if name.startswith("torch_"):
        return TorchRuntime(model, name == "torch_bf16", num_threads, device)
    if torch.device(device).type != "cpu":
        raise RanetError(f"runtime {name!r} runs on the CPU only, got device {str(device)!r}")
    builders: dict[str, Callable[[], Runtime]] = {
        "onnxruntime": lambda: OrtRuntime(model, size, num_threads, onnx_model),
        "openvino": lambda: OpenVinoRuntime(model, size, False, num_threads, onnx_model),
        "openvino_bf16": lambda: OpenVinoRuntime(model, size, True, num_threads, onnx_model),
    }
    return builders[name]()
