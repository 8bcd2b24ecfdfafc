"""Simulated grasp dataset in the Jacquard layout, labelled by grasp trials in MuJoCo.

Each scene: procedural objects (or user meshes) dropped on the table and settled, rendered with exactly the
pick pipeline's camera, resolution and intrinsics, under domain randomisation (lights, table colour and texture,
small camera pose jitter, object colours; stereo-like depth noise with holes). Candidate grasps on each
object's mask are tested with a free-floating copy of the arm's gripper; the ones that hold are written as
Jacquard grasps. Per scene ``DIR/<scene>_0_{RGB.png, perfect_depth.tiff, stereo_depth.tiff, mask.png,
grasps.txt, negatives.txt}`` (and ``held_fraction.txt`` with ``--repeats``); ``DIR/index.json`` maps scenes to
object ids (object-wise splits) and ``DIR/report.json`` has the throughput and the repeatability of the labels.

Examples::

    python -m pipelines.make_dataset --out data/sim --scenes 3000 --seed 0 --workers 2
    python -m pipelines.make_dataset --out data/sim_test --scenes 300 --seed 1000 --workers 2
    python -m pipelines.make_dataset --out data/mine --scenes 50 --objects-dir my_meshes/ --object-scale 0.001
    # on-policy mining: the network's own candidates, then the states the loop goes through (lifted object out)
    python -m pipelines.make_dataset --out data/mined --scenes 500 --scene-types pile,packed,clutter \
        --objects-per-scene 1-8 --families seen --checkpoint ranet/weights/ranet_rgbd.safetensors --states 4 --workers 2
    python -m pipelines.make_dataset --out data/piles --scenes 2000 --objects-per-scene 1-8 \
        --scene-types clutter,pile,packed --families seen --workers 2
    # how robust the default planner's own choices are: each re-tried 5 times moved up to 2 mm / 3 deg
    python -m pipelines.make_dataset --out data/robust --scenes 300 --checkpoint ranet/weights/ranet_rgbd.safetensors \
        --critic ranet/weights/critic.safetensors --mine-planner ranet-dense --mine-top 16 --repeats 5 --states 4
    # the loop's own outcomes as labels: the arm makes every trial, not the floating gripper
    python -m pipelines.make_dataset --out data/arm --scenes 100 --checkpoint ranet/weights/ranet_rgbd.safetensors \
        --mine-planner ranet-dense --mine-top 16 --states 4 --trial-hand arm --workers 2
    # the trials as they were before sleeping islands and early verdicts (python -m pipelines.bench_trials)
    python -m pipelines.make_dataset --out data/exact --scenes 100 --trial-physics exact --workers 2

Re-running the same command resumes: scenes already in ``index.json`` are skipped. The same seed writes
identical files.
"""

from __future__ import annotations

import signal
import sys
from argparse import ArgumentTypeError
from collections.abc import Sequence

from pipelines._cli import ArgumentParser, Progress, run_cli
from pipelines.dataset import DatasetConfig, make_dataset, stereo_like_depth
from pipelines.dataset.generate import (
    DEFAULT_RANDOMIZE,
    MINE_PLANNERS,
    RANDOMIZE_PARTS,
    TRIAL_HANDS,
    parse_count_range,
)
from pipelines.picking.trials import TRIAL_PHYSICS

__all__ = ["DatasetConfig", "build_parser", "main", "make_dataset", "stereo_like_depth"]

def _count_range(text: str) -> tuple[int | None, int]:
    try:
        return parse_count_range(text)
    except ValueError as exc:
        raise ArgumentTypeError(str(exc)) from None


def build_parser() -> ArgumentParser:
    p = ArgumentParser(prog="python -m pipelines.make_dataset", description=__doc__.split("\n")[0])
    p.add_argument("--out", required=True, help="output folder")
    p.add_argument("--scenes", type=int, default=100)
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--objects-per-scene", type=_count_range, default=(None, 3),
                   help="objects per scene: N, or a range MIN-MAX drawn per scene (default 3)")
    p.add_argument("--scene-types", default="clutter",
                   help="comma-separated scene layouts drawn per scene: clutter, pile, packed (default clutter)")
    p.add_argument("--families", default=None,
                   help="object families or groups (primitive, household, held-out, seen, all, ...; default primitive)")
    p.add_argument("--workers", type=int, default=1)
    p.add_argument("--objects-dir", default=None, help="folder of .obj/.stl meshes")
    p.add_argument("--object-scale", type=float, default=1.0)
    p.add_argument("--no-randomize", action="store_true", help="disable domain randomisation")
    p.add_argument("--randomize", default=DEFAULT_RANDOMIZE, dest="randomize_parts",
                   help=f"what domain randomisation varies, comma-separated of {', '.join(RANDOMIZE_PARTS)} "
                   f"(default {DEFAULT_RANDOMIZE})")
    p.add_argument("--centres", type=int, default=4, help="candidate centres per object")
    p.add_argument("--angles", type=int, default=4, help="candidate angles per centre")
    p.add_argument("--states", type=int, default=1,
                   help="states labelled per scene: after each, the object the loop would lift is taken out")
    p.add_argument("--checkpoint", default=None,
                   help="on-policy mining: trial this network's top candidates in every state (run folder or "
                   ".safetensors)")
    p.add_argument("--mine-top", type=int, default=8, help="network candidates trialled per state")
    p.add_argument("--critic", default=None,
                   help="with --checkpoint: the network's candidates in the order of this grasp critic "
                   "(python -m pipelines.train_critic), so its own top choices are trialled (hard negatives)")
    p.add_argument("--repeats", type=int, default=0, metavar="N",
                   help="with --checkpoint: try each network candidate N more times with its pose moved up to 2 mm "
                   "and 3 deg, written to _held_fraction.txt (the critic learns how robust a grasp is; default 0)")
    p.add_argument("--mine-planner", default="ranet", choices=MINE_PLANNERS,
                   help="with --checkpoint: whose candidates are mined, ranet's (the default) or ranet-dense's "
                   "(the loop's default planner: with the grid where the critic is unsure)")
    p.add_argument("--trial-physics", default="fast", choices=TRIAL_PHYSICS,
                   help="fast (default): sleeping islands and early verdicts; exact: every body every step, every "
                   "trial to its end (python -m pipelines.bench_trials compares them)")
    p.add_argument("--trial-lift-s", type=float, default=0.25,
                   help="seconds a trial takes for its 15 cm lift (default 0.25, the labels so far); 0.75 lifts "
                   "like the arm (pipelines.picking.trials.ARM_LIFT_S)")
    p.add_argument("--trial-hand", default="floating", choices=TRIAL_HANDS,
                   help="who makes the trials: floating (default), the floating gripper; arm, the arm itself as the "
                   "loop moves it (its IK, straight descent, close, lift and hold; about 2.5x the CPU)")
    return p


def _stop(signum, frame):
    raise KeyboardInterrupt  # SIGTERM (kill, timeout) stops like Ctrl-C: the labelled scenes are kept


def main(argv: Sequence[str] | None = None) -> int:
    a = build_parser().parse_args(argv)
    signal.signal(signal.SIGTERM, _stop)
    cfg = DatasetConfig(out=a.out, scenes=a.scenes, seed=a.seed, objects_per_scene=a.objects_per_scene[1],
                        min_objects=a.objects_per_scene[0], scene_types=a.scene_types, families=a.families,
                        workers=a.workers, objects_dir=a.objects_dir, object_scale=a.object_scale,
                        randomize=not a.no_randomize, centres=a.centres, angles=a.angles, states=a.states,
                        checkpoint=a.checkpoint, mine_top=a.mine_top, randomize_parts=a.randomize_parts,
                        trial_physics=a.trial_physics, critic=a.critic,
                        trial_lift_s=a.trial_lift_s, repeats=a.repeats, mine_planner=a.mine_planner,
                        trial_hand=a.trial_hand)
    with Progress("scenes", unit="scene") as bar:
        r = make_dataset(cfg, on_scene=lambda info, done: bar.advance(done, grasps=info["grasps"]),
                         on_start=bar.on_start)
    rate = r["retest_success_rate"]
    print(f"{r['scenes']} scenes in {a.out}: {r['grasps_per_scene']:.1f} grasps and "
          f"{r['negatives_per_scene']:.1f} negatives/scene from {r['trials_per_scene']:.1f} trials/scene, "
          f"{r['labels_per_cpu_s']:.1f} labels per CPU-second, {r['scenes_per_s_per_core']:.2f} scenes/s/core, "
          f"re-test success {'n/a' if rate is None else f'{100 * rate:.1f}%'}")
    return 0


if __name__ == "__main__":
    sys.exit(run_cli(main))
