"""Score a checkpoint on a dataset with the rectangle metric, or draw its maps and grasps for one image.

Examples::

    python -m pipelines.detect --dataset data/sim_fresh --format jacquard --split all \
        --checkpoint runs/ranet_rgbd --json runs/ranet_rgbd/fresh.json
    python -m pipelines.detect --dataset data/sim --split object --checkpoint runs/ranet_rgbd/model.safetensors \
        --json object.json --precision fp32
    python -m pipelines.detect --dataset data/sim --split object --checkpoint runs/ranet_rgbd \
        --json object_ort.json --runtime onnxruntime
    python -m pipelines.detect --rgb scene_0_RGB.png --depth scene_0_perfect_depth.tiff \
        --checkpoint runs/ranet_rgbd --out fig8.png

``--split image|object`` scores the same held-out images that training validated on (same ``--seed``);
``--split all`` scores every image of the folder. Scoring uses :class:`ranet.detector.GraspDetector`, so it
runs exactly the inference path of the pick pipeline, in the original image's pixel coordinates.
"""

from __future__ import annotations

import argparse
from collections.abc import Sequence

from pipelines._cli import ArgumentParser, families_arg, run_cli
from pipelines.study.detection import DetectConfig, detect, draw, score
from ranet.data import DEPTH_FILES, FORMATS, SPLITS
from ranet.detector import PRECISIONS
from ranet.errors import RanetError
from ranet.runtimes import RUNTIMES, choose_runtime
from scenes.objects import HELD_OUT_FAMILIES


def build_parser() -> argparse.ArgumentParser:
    p = ArgumentParser(prog="python -m pipelines.detect", description=__doc__.split("\n")[0])
    p.add_argument("--checkpoint", default=None, help="run folder or model.safetensors (default: shipped)")
    p.add_argument("--dataset", default=None)
    p.add_argument("--format", default="jacquard", help=f"one of {', '.join(FORMATS)}")
    p.add_argument("--split", default="image", help=f"one of {', '.join(SPLITS)}")
    p.add_argument("--depth-file", dest="depth", default="perfect_depth",
                   help=f"Jacquard depth file: {', '.join(DEPTH_FILES)}")
    p.add_argument("--seed", type=int, default=0, help="split seed (same as training)")
    p.add_argument("--holdout-families", type=families_arg, default=HELD_OUT_FAMILIES,
                   help=f"families on the test side of --split family (default {','.join(HELD_OUT_FAMILIES)})")
    p.add_argument("--json", default=None, help="write the scores here")
    p.add_argument("--rgb", default=None, help="RGB image (PNG)")
    p.add_argument("--depth", dest="depth_image", default=None, help="depth image (TIFF, metres)")
    p.add_argument("--out", default=None, help="figure PNG for --rgb/--depth")
    p.add_argument("--precision", default="auto", help=f"one of {', '.join(PRECISIONS)} (auto: bf16 only where the "
                   "CPU has native bf16)")
    p.add_argument("--max-grasps", type=int, default=3)
    p.add_argument("--critic", default=None, help="grasp critic (python -m pipelines.train_critic): the best grasp of "
                   "an image is its choice among the network's top 8 peaks at 12 angles each, and the critic's AUC "
                   "on the trials is reported next to the quality's")
    p.add_argument("--runtime", default=None,
                   help=f"inference runtime, one of {', '.join(RUNTIMES)} (default: the fastest installed "
                   "one of the precision on this CPU, printed at start-up)")
    return p


def main(argv: Sequence[str] | None = None) -> int:
    cfg = DetectConfig(**vars(build_parser().parse_args(argv)))
    if cfg.runtime is None:
        print(choose_runtime(cfg.precision).line())
    result = detect(cfg)
    if isinstance(result, dict):
        auc = "" if result["quality_auc"] is None else (
            f", quality AUC {result['quality_auc']:.3f} ({result['positives']} held / {result['negatives']} failed)")
        if result.get("critic_auc") is not None:
            auc += f", critic AUC {result['critic_auc']:.3f}"
        wrong = result["images"] - result["correct"]
        why = f"; of the {wrong} wrong, {result['wrong_on_failed_trial']} on a failed trial and " \
              f"{result['wrong_unlabelled']} where no grasp was trialled" if wrong else ""
        print(f"{result['format']} {result['split']}: accuracy {result['accuracy']:.3f} "
              f"({result['correct']}/{result['images']} images){auc}{why}")
    else:
        print(f"wrote {result}")
    return 0


__all__ = ["DetectConfig", "detect", "score", "draw", "main", "RanetError"]

if __name__ == "__main__":
    raise SystemExit(run_cli(main))
