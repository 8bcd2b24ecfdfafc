"""Precision and runtime chosen from what the CPU can do (:mod:`ranet.cpu`, :func:`ranet.runtimes.choose_runtime`).

The decision is tested in-process under oneDNN ceilings set with ``monkeypatch`` (what ``ONEDNN_MAX_CPU_ISA``
makes oneDNN use); CI also runs the training and inference tests with the variable set for the whole process
(``.ci/run``), so the kernels a CPU without native bf16 runs are exercised there too.
"""

import json
import os
import subprocess
import sys

import numpy as np
import pytest
import torch

from ranet.cpu import cpu_capability, native_bf16, resolve_precision
from ranet.errors import RanetError
from ranet.runtimes import FASTEST_FIRST, available_runtimes, choose_runtime

SILICON_BF16 = torch.cpu._is_amx_tile_supported() or torch.cpu._is_avx512_bf16_supported()


@pytest.fixture
def no_native_bf16(monkeypatch):
    """oneDNN limited to AVX-512F: the kernels, precision and runtime of a CPU without native bf16."""
    monkeypatch.setenv("ONEDNN_MAX_CPU_ISA", "AVX512_CORE")
    monkeypatch.delenv("DNNL_MAX_CPU_ISA", raising=False)


def _fastest_installed(precision):
    return next(n for n in FASTEST_FIRST[precision] if n in available_runtimes())


@pytest.mark.parametrize("ceiling", ["AVX512_CORE", "AVX2", "avx512_core_vnni", "SSE41"])
def test_a_ceiling_without_bf16_arithmetic_means_no_native_bf16(monkeypatch, ceiling):
    monkeypatch.setenv("ONEDNN_MAX_CPU_ISA", ceiling)
    cap = cpu_capability()
    assert cap.onednn_max_isa == ceiling.upper() and not cap.native_bf16 and not native_bf16()
    assert cap.kind in ("avx512", "avx2-or-older")
    assert resolve_precision("auto") == ("fp32", resolve_precision("auto")[1])


def test_without_a_ceiling_native_bf16_is_what_the_silicon_has(monkeypatch):
    monkeypatch.delenv("ONEDNN_MAX_CPU_ISA", raising=False)
    monkeypatch.delenv("DNNL_MAX_CPU_ISA", raising=False)
    assert native_bf16() == SILICON_BF16
    monkeypatch.setenv("ONEDNN_MAX_CPU_ISA", "AVX512_CORE_AMX")  # a ceiling above this CPU changes nothing
    assert native_bf16() == SILICON_BF16
    assert resolve_precision("auto")[0] == ("bf16" if SILICON_BF16 else "fp32")


def test_forced_precisions_and_unknown_ones(no_native_bf16):
    assert resolve_precision("bf16") == ("bf16", "asked for")
    assert resolve_precision("fp32") == ("fp32", "asked for")
    with pytest.raises(RanetError, match="auto, bf16, fp32"):
        resolve_precision("fp16")


def test_without_native_bf16_the_default_is_the_fastest_installed_fp32_runtime(no_native_bf16):
    choice = choose_runtime()
    assert choice.precision == "fp32" and choice.name == _fastest_installed("fp32")
    assert choice.name != "torch_bf16"
    line = choice.line()
    assert line.startswith(f"inference: runtime {choice.name} (fp32): ") and "native bf16" in line
    assert "\n" not in line


@pytest.mark.skipif(not SILICON_BF16, reason="this CPU has no native bf16")
def test_with_native_bf16_the_default_is_the_fastest_installed_bf16_runtime(monkeypatch):
    monkeypatch.delenv("ONEDNN_MAX_CPU_ISA", raising=False)
    monkeypatch.delenv("DNNL_MAX_CPU_ISA", raising=False)
    choice = choose_runtime()
    assert choice.precision == "bf16" and choice.name == _fastest_installed("bf16")


def test_explicit_precisions_and_devices(no_native_bf16):
    assert choose_runtime("fp32").name == "torch_fp32"  # the reference
    assert choose_runtime("bf16").precision == "bf16"  # forced: honoured even where emulated
    assert choose_runtime("bf16", "meta").name == "torch_bf16"  # other devices: torch
    assert choose_runtime("auto", "meta").name == "torch_fp32"


def test_detector_default_follows_the_cpu(no_native_bf16):
    from ranet.detector import GraspDetector
    from ranet.model import RanetConfig, build_model

    det = GraspDetector(build_model(RanetConfig(base_width=8)))
    assert det.precision == "fp32" and det.runtime.name == _fastest_installed("fp32")
    assert det.choice.name == det.runtime.name
    named = GraspDetector(build_model(RanetConfig(base_width=8)), runtime="torch_fp32")
    assert named.choice.why == "asked for"


def test_training_defaults_to_fp32_without_native_bf16_and_records_it(no_native_bf16, tiny_jacquard, tmp_path):
    from ranet.train import TrainConfig, train

    m = train(TrainConfig(dataset=tiny_jacquard, out=str(tmp_path / "run"), epochs=1, batch_size=4, base_width=8,
                          size=64, progress=False, augment=False, max_train_images=4))
    assert m["precision"] == "fp32" and "native bf16" in m["precision_why"]
    prov = m["provenance"]
    assert prov["precision"] == "fp32" and prov["cpu"]["native_bf16"] is False
    assert prov["cpu"]["onednn_max_isa"] == "AVX512_CORE"
    with open(tmp_path / "run" / "config.json") as f:  # the model card records it too
        assert json.load(f)["training"]["provenance"]["versions"]["torch"] == torch.__version__


def test_batches_are_even_or_single():
    from ranet.train import TrainConfig, epoch_batches

    order = np.arange(11)
    assert [len(b) for b in epoch_batches(order, 4)] == [4, 4, 2]  # 3 left: one image sits this epoch out
    assert [len(b) for b in epoch_batches(np.arange(9), 4)] == [4, 4, 1]
    assert [len(b) for b in epoch_batches(np.arange(3), 1)] == [1, 1, 1]
    assert np.concatenate(epoch_batches(order, 4)).tolist() == list(range(10))
    with pytest.raises(RanetError, match="batch size must be 1 or even, got 3"):
        TrainConfig(dataset="d", out="o", batch_size=3)


@pytest.mark.parametrize("precision", ["auto", "bf16"])
def test_training_with_an_odd_remainder_runs_in_a_process_limited_to_avx512(tiny_jacquard, tmp_path, precision):
    """The abort of issue 23 (oneDNN's AVX-512 1x1 backward kernel on a mini-batch of 3, width 8, 2 threads) lives
    in the kernels a process selects at start, so only a process started under the ceiling shows it: 7 images in
    batches of 4 (a last batch of 3) train in fp32 (auto) and in emulated bf16 (forced)."""
    env = {**os.environ, "ONEDNN_MAX_CPU_ISA": "AVX512_CORE", "OMP_NUM_THREADS": "2"}
    out = tmp_path / "run"
    proc = subprocess.run([sys.executable, "-m", "pipelines.train", "--dataset", tiny_jacquard, "--out", str(out),
                           "--epochs", "1", "--batch-size", "4", "--max-train-images", "7", "--size", "64",
                           "--base-width", "8", "--no-progress", "--precision", precision, "--split", "all"],
                          env=env, capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, proc.stderr[-2000:]
    with open(out / "metrics.json") as f:
        assert json.load(f)["precision"] == ("fp32" if precision == "auto" else "bf16")
