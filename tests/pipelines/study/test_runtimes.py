"""Runtime agreement / latency (:mod:`pipelines.study.runtimes`) and the export entry point."""

import os

import pytest
import torch

from pipelines._cli import run_cli
from pipelines.study import StudyError
from pipelines.study.runtimes import runtime_agreement, runtime_latency, verify_onnx
from ranet.checkpoint import DEFAULT_CHECKPOINT, save_checkpoint
from ranet.data import Normalization
from ranet.model import RanetConfig, build_model
from ranet.runtimes import available_runtimes

needs_ort = pytest.mark.skipif("onnxruntime" not in available_runtimes(), reason="pip install -e '.[onnx]'")


@pytest.fixture(scope="module")
def tiny_checkpoint(tmp_path_factory):
    torch.manual_seed(0)
    m = build_model(RanetConfig(base_width=8))
    with torch.no_grad():
        m.train()
        m(torch.randn(2, 4, 64, 64))
    out = tmp_path_factory.mktemp("ckpt")
    save_checkpoint(out, m.eval(), Normalization(size=64))
    return str(out)


@pytest.mark.skipif(not os.path.isfile(DEFAULT_CHECKPOINT), reason="no shipped checkpoint")
def test_every_runtime_agrees_with_torch_fp32_on_a_rendered_frame():
    """The shipped checkpoint at 224², one rendered scene: every installed runtime's best grasp within 2 px / 10°
    of torch fp32's; maps within 1e-4 (fp32 runtimes) or 0.05 (bf16 runtimes)."""
    names = available_runtimes()
    r = runtime_agreement(1, None, names)
    assert r["scenes"] == 1 and set(r["runtimes"]) == set(names)
    for name, row in r["runtimes"].items():
        assert row["agreement"] == 1.0, (name, row)
        assert row["max_abs_diff"] <= (0.05 if "bf16" in name else 1e-4), (name, row)


def test_latency_side_by_side(tiny_checkpoint):
    r = runtime_latency(tiny_checkpoint, ["torch_fp32", "torch_bf16"], runs=2, warmup=1, num_threads=1)
    assert r["size"] == 64 and set(r["runtimes"]) == {"torch_fp32", "torch_bf16"}
    for row in r["runtimes"].values():
        assert 0 < row["median_ms"] <= row["p90_ms"] and row["threads"] == 1
    with pytest.raises(StudyError, match="runs must be"):
        runtime_latency(tiny_checkpoint, ["torch_fp32"], runs=0)


@needs_ort
def test_export_cli_writes_and_checks(tiny_checkpoint, tmp_path, capsys):
    from pipelines import export

    out = tmp_path / "tiny.onnx"
    assert run_cli(export.main, ["--checkpoint", tiny_checkpoint, "--out", str(out), "--scenes", "1"]) == 0
    printed = capsys.readouterr().out
    assert out.is_file() and "best grasp identical in 1/1 scenes" in printed
    r = verify_onnx(str(out), tiny_checkpoint, n_scenes=1)
    assert r["max_abs_diff"] <= 1e-4 and r["all_identical"]


def test_export_cli_missing_checkpoint_exits_2_with_one_line(tmp_path, capsys):
    from pipelines import export

    rc = run_cli(export.main, ["--checkpoint", str(tmp_path / "nope"), "--out", str(tmp_path / "m.onnx"),
                               "--scenes", "0"])
    err = capsys.readouterr().err
    assert rc == 2 and err.count("\n") == 1 and err.startswith("error:") and "nope" in err
    assert not (tmp_path / "m.onnx").exists()
