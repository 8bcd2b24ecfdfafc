"""Inference runtimes (:mod:`ranet.runtimes`) against torch fp32 on a tiny network at 64².

Tolerances on the raw maps (all in [-1, 1]): fp32 runtimes (onnxruntime, openvino) within 1e-4 of torch fp32
(seen: ~2e-7), bf16 runtimes (torch_bf16, openvino_bf16) within 0.05 (seen: ~4e-3). Best grasp: fp32 runtimes
at the same pixel with the angle within 0.01°, bf16 runtimes within 2 px and 10° (the benchmark suite's rule).
"""

import importlib.util
import math

import pytest
import torch

from ranet.errors import RanetError
from ranet.model import RanetConfig, build_model
from ranet.postprocess import PostprocessConfig, detect_grasps
from ranet.runtimes import RUNTIMES, available_runtimes, check_runtime, make_runtime

FP32_TOL, BF16_TOL = 1e-4, 0.05
SIZE = 64


@pytest.fixture(scope="module")
def model():
    torch.manual_seed(0)
    m = build_model(RanetConfig(base_width=8))
    with torch.no_grad():  # non-trivial BN statistics
        m.train()
        m(torch.randn(2, 4, SIZE, SIZE))
    return m.eval()


@pytest.fixture(scope="module")
def x():
    return torch.randn(1, 4, SIZE, SIZE, generator=torch.Generator().manual_seed(1))


def _best(maps):
    m = maps[0].numpy()
    g = detect_grasps(m[0], m[1], m[2], m[3], PostprocessConfig(threshold=0.0), max_grasps=1)
    return g[0]


def test_torch_runtimes_are_always_available():
    assert {"torch_fp32", "torch_bf16"} <= set(available_runtimes())
    assert set(available_runtimes()) <= set(RUNTIMES)


@pytest.mark.parametrize("name", available_runtimes())
def test_installed_runtime_matches_torch_fp32(model, x, name):
    ref = make_runtime("torch_fp32", model, SIZE)(x)
    rt = make_runtime(name, model, SIZE)
    out = rt(x)
    assert out.dtype == torch.float32 and out.shape == (1, 4, SIZE, SIZE)
    diff = float((out - ref).abs().max())
    a, b = _best(ref), _best(out)
    px = math.hypot(a.center[0] - b.center[0], a.center[1] - b.center[1])
    deg = abs(math.degrees((a.angle - b.angle + math.pi / 2) % math.pi - math.pi / 2))
    if rt.precision == "fp32":
        assert diff <= FP32_TOL, diff
        assert a.center == b.center and deg < 0.01
    else:
        assert diff <= BF16_TOL, diff
        assert px <= 2.0 and deg <= 10.0


@pytest.mark.parametrize("name", [n for n in available_runtimes() if not n.startswith("torch_")])
def test_onnx_runtimes_take_a_batch_and_other_threads(model, name):
    rt = make_runtime(name, model, SIZE, num_threads=1)
    assert rt.num_threads == 1
    xb = torch.randn(2, 4, SIZE, SIZE, generator=torch.Generator().manual_seed(2))
    ref = make_runtime("torch_fp32", model, SIZE)(xb)
    tol = FP32_TOL if rt.precision == "fp32" else BF16_TOL
    assert float((rt(xb) - ref).abs().max()) <= tol


@pytest.mark.parametrize("name", [n for n in available_runtimes() if not n.startswith("torch_")])
def test_onnx_runtimes_compiled_for_one_size_still_take_others(model, name):
    # the runtime graph fixes the image size (whole-row pooling); another size goes through the any-size graph
    rt = make_runtime(name, model, SIZE)
    tol = FP32_TOL if rt.precision == "fp32" else BF16_TOL
    for shape in ((1, 4, 96, 96), (1, 4, 64, 80), (1, 4, SIZE, SIZE)):
        xs = torch.randn(*shape, generator=torch.Generator().manual_seed(sum(shape)))
        out = rt(xs)
        assert out.shape == (1, 4, *shape[2:])
        assert float((out - make_runtime("torch_fp32", model, SIZE)(xs)).abs().max()) <= tol


def test_torch_runtime_sets_the_threads(model):
    before = torch.get_num_threads()
    try:
        assert make_runtime("torch_fp32", model, SIZE, num_threads=1).num_threads == 1
        assert torch.get_num_threads() == 1
    finally:
        torch.set_num_threads(before)
    with pytest.raises(RanetError, match="num_threads"):
        make_runtime("torch_fp32", model, SIZE, num_threads=0)


def test_unknown_runtime_lists_the_choices(model):
    with pytest.raises(RanetError) as err:
        make_runtime("tensorrt", model, SIZE)
    msg = str(err.value)
    assert "'tensorrt'" in msg and all(n in msg for n in RUNTIMES) and "\n" not in msg


@pytest.mark.parametrize("name, extra", [("onnxruntime", "onnx"), ("openvino", "openvino"),
                                         ("openvino_bf16", "openvino")])
def test_missing_runtime_names_the_extra(monkeypatch, name, extra):
    real = importlib.util.find_spec
    hidden = {"onnxruntime", "openvino"}
    monkeypatch.setattr(importlib.util, "find_spec", lambda mod, *a: None if mod in hidden else real(mod, *a))
    with pytest.raises(RanetError) as err:
        check_runtime(name)
    msg = str(err.value)
    assert f"pip install -e '.[{extra}]'" in msg and name in msg and "\n" not in msg
    assert name not in available_runtimes()


def test_onnx_runtimes_run_on_the_cpu_only(model):
    with pytest.raises(RanetError, match="CPU only"):
        make_runtime("onnxruntime", model, SIZE, device="meta")


def test_the_default_is_the_fastest_installed_runtime_of_the_cpus_precision():
    from ranet.cpu import native_bf16
    from ranet.runtimes import FASTEST_FIRST, default_runtime

    first = next(n for n in FASTEST_FIRST["bf16" if native_bf16() else "fp32"] if n in available_runtimes())
    assert default_runtime() == first
    assert default_runtime("fp32") == "torch_fp32"
    assert default_runtime("bf16", "meta") == "torch_bf16"  # other devices: torch
