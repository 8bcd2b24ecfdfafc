"""Export a RANET checkpoint to ONNX and check it against torch fp32 on rendered frames.

Examples::

    python -m pipelines.export --checkpoint runs/ranet_rgbd --out ranet.onnx
    python -m pipelines.export --out ranet_static.onnx --static --opset 18

The graph has batch norms folded (as the detector runs it), input ``input`` (B, C, S, S) float32 normalised as
:mod:`ranet.data` does, output ``maps`` (B, 4, S, S): quality, cos 2θ, sin 2θ, encoded width. The checkpoint's
normalisation is stored in the model's metadata (``ranet.normalization``). After the export, onnxruntime runs
the written file on ``--scenes`` rendered scenes and the largest map difference to torch fp32 and whether the
best grasp is identical are printed. Needs the ``onnx`` extra: ``pip install -e '.[onnx]'``.
"""

from __future__ import annotations

from collections.abc import Sequence

from pipelines._cli import ArgumentParser, PipelineError, run_cli
from pipelines.study.runtimes import verify_onnx
from ranet.export import DEFAULT_OPSET, export_onnx
from ranet.runtimes import check_runtime

__all__ = ["main"]


def build_parser() -> ArgumentParser:
    p = ArgumentParser(prog="python -m pipelines.export", description=__doc__.split("\n")[0])
    p.add_argument("--checkpoint", default=None, help="run folder or .safetensors file (default: the shipped one)")
    p.add_argument("--out", required=True, help="the ONNX file to write")
    p.add_argument("--opset", type=int, default=DEFAULT_OPSET, help=f"ONNX opset (default: {DEFAULT_OPSET})")
    p.add_argument("--static", action="store_true", help="fix the input at (1, C, S, S) (default: symbolic size)")
    p.add_argument("--scenes", type=int, default=5, help="rendered scenes for the check (default: 5; 0: skip)")
    return p


def main(argv: Sequence[str] | None = None) -> int:
    a = build_parser().parse_args(argv)
    if a.scenes < 0:
        raise PipelineError(f"--scenes must be >= 0, got {a.scenes}")
    if a.scenes:
        check_runtime("onnxruntime")  # before the export: say now that the check cannot run
    path = export_onnx(a.checkpoint, a.out, opset=a.opset, dynamic_size=not a.static)
    print(f"wrote {path} (opset {a.opset}, {'static' if a.static else 'dynamic'} size)")
    if not a.scenes:
        return 0
    r = verify_onnx(path, a.checkpoint, n_scenes=a.scenes)
    same = sum(r["best_grasp_identical"])
    print(f"onnxruntime vs torch fp32 on {r['scenes']} rendered scenes: max |map difference| "
          f"{r['max_abs_diff']:.2e}; best grasp identical in {same}/{r['scenes']} scenes")
    return 0 if r["all_identical"] else 1


if __name__ == "__main__":
    raise SystemExit(run_cli(main))
