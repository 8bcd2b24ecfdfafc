"""The options of one closed-loop round, declared once: ``pick`` and ``evaluate`` build their flags from them."""

from __future__ import annotations

import math
import numbers
import os
from dataclasses import dataclass, field

from pipelines.common.flags import flag
from pipelines.picking.errors import PickingError
from pipelines.picking.information import COLLISION_CHECKS, OBSERVED, SIMULATOR
from pipelines.picking.planners import (
    CEILINGS,
    CRITIC_PLANNERS,
    PLANNERS,
    check_planner_name,
    resolve_calibrator,
    resolve_critic,
)
from ranet.critic import NO_CRITIC
from ranet.errors import RanetError
from ranet.runtimes import RUNTIMES, RuntimeChoice, check_runtime, choose_runtime
from scenes.noise import DEPTH_NOISE
from scenes.objects import families_problem
from scenes.scene import SCENES, check_scene_name, scene_names

DEFAULT_PLANNER = "ranet-dense"  # since issue 25, round 10 (README); --planner ranet: the figures before it
PLACES = ("park", "bin")
# planners that run RANET
NETWORK_RUNTIME_PLANNERS = ("ranet", "ranet-raw", "ranet-dense", "ranet-lookahead", "sim-oracle")


@dataclass
class RoundConfig:
    """One round: which scene, which planner, which seed. Fields with ``flag(...)`` are command-line flags."""

    scene: str = field(default="clutter", metadata=flag("registered scene", choices=scene_names))
    planner: str = field(default=DEFAULT_PLANNER, metadata=flag(
        "grasp planner, or module:factory for your own", choices=lambda: PLANNERS))
    seed: int = field(default=0, metadata=flag("the round's seed: scene, objects and planner randomness"))
    objects: int | None = field(default=None, metadata=flag("number of objects (default: the scene's)", type=int))
    objects_dir: str | None = field(default=None, metadata=flag("folder of .obj/.stl meshes to use as objects"))
    object_scale: float = field(default=1.0, metadata=flag("scale applied to user meshes"))
    families: str | None = field(default=None, metadata=flag(
        "object families, comma-separated names or groups (primitive, household, held-out, seen, all, revolved, "
        "extruded, organic, flat, carton, random; default: primitive)"))
    checkpoint: str | None = field(default=None, metadata=flag(
        "RANET checkpoint (run folder or model.safetensors; default: the shipped one)"))
    critic: str | None = field(default=None, metadata=flag(
        "grasp critic (folder or critic.safetensors, python -m pipelines.train_critic): the ranet planners try "
        "their candidates in the order of its P(success) instead of the network's quality; several joined by "
        "commas: an ensemble, its logits averaged; default: the shipped one (ranet/weights/critic.safetensors) for "
        "ranet, ranet-raw and ranet-dense; none: the network's own order"))
    calibrator: str | None = field(default=None, metadata=flag(
        "grasp calibrator (JSON, docs/calib/run.sh): the quality recorded for each candidate of the ranet planners "
        "with a critic becomes its calibrated P(success), fitted on executed attempts of the seen families (the "
        "order stays the critic's); default: ranet/weights/calibrator.json if it exists (none is shipped: "
        "ranet/weights/candidates/calibrator_seen.json is a candidate); none: the critic's P"))
    depth_noise: str = field(default="none", metadata=flag(
        "sensor noise on the depth the planner sees (gaussian: sigma 2 mm; stereo: the dataset's stereo-like depth)",
        choices=lambda: DEPTH_NOISE))
    runtime: str | None = field(default=None, metadata=flag(
        "inference runtime of the network (default: the fastest installed for this CPU: bf16 only where the CPU "
        "has native bf16, e.g. openvino_bf16 on AMX, openvino in fp32 elsewhere; printed at start-up)",
        choices=lambda: RUNTIMES))
    place: str = field(default="park", metadata=flag(
        "what happens to a lifted object: park (taken out of the scene at once, the protocol's removal; "
        "evaluate's default) or bin (carried to the bin beside the table and released; pick's default)",
        choices=lambda: PLACES))
    collision_check: str | None = field(default=None, metadata=flag(
        "how the round drops colliding candidates: observed (the gripper, its approach included, against the "
        "depth image and the table plane; what the camera missed is left to physics) or simulator (MuJoCo's "
        "contacts with every object: the earlier figures); default: observed for network planners, simulator for "
        "the privileged ones (oracle, sim-oracle, ranet-lookahead), which take no other",
        choices=lambda: COLLISION_CHECKS))
    stop_below: float | None = field(default=None, metadata=flag(
        "the calibrated stop rule: end the round with 'no grasp worth trying' when the best executable grasp's "
        "quality is below this (choose it on seen families: python -m pipelines.calibration RUN --stop-rate 0.5); "
        "default: off, every executable grasp is tried", type=float))
    max_failures_in_a_row: int = 2  # the round stops after this many failed attempts in a row
    max_attempts: int | None = None  # default: 2 x objects + 2
    speed_fraction: float = 0.6  # fraction of the Panda's velocity/acceleration/jerk limits

    def __post_init__(self):
        check_scene_name(self.scene)
        check_planner_name(self.planner)
        if self.runtime is not None:
            check_runtime(self.runtime)
        if self.place not in PLACES:
            raise PickingError(f"unknown --place {self.place!r}; valid: {', '.join(PLACES)}")
        if self.collision_check is not None and self.collision_check not in COLLISION_CHECKS:
            raise PickingError(f"unknown --collision-check {self.collision_check!r}; valid: "
                               f"{', '.join(COLLISION_CHECKS)}")
        if self.collision_check == OBSERVED and self.planner in CEILINGS:
            raise PickingError(f"--collision-check observed: {self.planner} is a privileged planner (a ceiling) and "
                               "checks collisions in the simulator; leave the flag out")
        if self.critic is not None and self.critic != NO_CRITIC:
            if self.planner not in CRITIC_PLANNERS:
                raise PickingError(f"--critic re-orders the network's candidates: it needs --planner "
                                   f"{' or '.join(CRITIC_PLANNERS)}, not {self.planner!r}")
            from ranet.critic import check_critic

            try:
                check_critic(self.critic)
            except RanetError as exc:
                raise PickingError(str(exc)) from None
        if self.calibrator is not None and self.calibrator != "none":
            if self.planner not in CRITIC_PLANNERS or self.critic == NO_CRITIC:
                raise PickingError(f"--calibrator re-scores the critic's candidates: it needs --planner "
                                   f"{' or '.join(CRITIC_PLANNERS)} with a critic")
            from ranet.calibrator import Calibrator
            from ranet.critic import check_critic

            try:
                cal = Calibrator.load(self.calibrator)
                judge = cal.judge_path(self.calibrator)
                for member in judge.split(",") if judge else ():
                    check_critic(member)
            except RanetError as exc:
                msg = str(exc)  # named by the calibrator's path, or by its judge's (then the flag says whose)
                msg = msg if self.calibrator in msg else f"--calibrator {self.calibrator}: {msg}"
                raise PickingError(msg) from None
            if cal.needs_twin:
                from pipelines.picking.planners.twin import twin_config

                twin_config(cal.twin, self.calibrator)
        if self.depth_noise not in DEPTH_NOISE:
            raise PickingError(f"unknown depth noise {self.depth_noise!r}; valid: {', '.join(DEPTH_NOISE)}")
        if isinstance(self.seed, bool) or not isinstance(self.seed, numbers.Integral) or self.seed < 0:
            raise PickingError(f"--seed must be an integer >= 0, got {self.seed!r}")
        if self.objects is not None and (isinstance(self.objects, bool) or int(self.objects) < 1):
            raise PickingError(f"--objects must be a positive integer, got {self.objects}")
        if not (math.isfinite(self.object_scale) and self.object_scale > 0):
            raise PickingError(f"--object-scale must be a positive number, got {self.object_scale}")
        if self.stop_below is not None and not (isinstance(self.stop_below, numbers.Real)
                                                and math.isfinite(self.stop_below)):
            raise PickingError(f"--stop-below must be a finite quality, got {self.stop_below!r}")
        if not 0 < self.speed_fraction <= 1:
            raise PickingError(f"speed fraction must be in (0, 1], got {self.speed_fraction}")
        if self.objects_dir is not None and not os.path.isdir(self.objects_dir):
            raise PickingError(f"objects dir {self.objects_dir!r} does not exist")
        why = families_problem(self.families, self.objects_dir)
        if why:
            raise PickingError(why)

    def resolved_collision_check(self) -> str:
        """The check this config's rounds apply (by name: a ``module:factory`` planner that declares itself
        privileged is only known once built, see :func:`pipelines.picking.information.collision_rule`)."""
        if self.planner in CEILINGS:
            return SIMULATOR
        return self.collision_check or OBSERVED

    def resolved_critic(self) -> str | None:
        """The critic this config's planner uses: the given one, the shipped one by default for the planners it
        orders (:data:`CRITIC_PLANNERS`), None for ``none`` and for every other planner."""
        return resolve_critic(self.planner, self.critic)

    def resolved_calibrator(self) -> str | None:
        """The calibrator of this config's planner's recorded quality (see :func:`resolve_calibrator`)."""
        return resolve_calibrator(self.planner, self.critic, self.calibrator)

    def inference_choice(self) -> RuntimeChoice | None:
        """The network's runtime, precision and why, for planners that run RANET (None for the others)."""
        if self.planner not in NETWORK_RUNTIME_PLANNERS:
            return None
        if self.runtime is not None:
            return RuntimeChoice(self.runtime, "bf16" if self.runtime.endswith("bf16") else "fp32", "asked for")
        return choose_runtime()

    @property
    def n_objects(self) -> int:
        return int(self.objects) if self.objects is not None else SCENES[self.scene]["objects"]


def log_file_name(cfg: RoundConfig) -> str:
    """Default MCAP file name of a round: ``<scene>_<planner>_seed<seed>.mcap``."""
    planner = cfg.planner.replace(":", "_").replace(".", "_").replace(os.sep, "_")
    noise = "" if cfg.depth_noise == "none" else f"_{cfg.depth_noise}"
    return f"{cfg.scene}_{planner}{noise}_seed{cfg.seed}.mcap"
