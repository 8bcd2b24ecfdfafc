"""One closed-loop round, shared by ``pipelines.pick`` and ``pipelines.evaluate``.

observe -> plan grasps (best first) -> IK for pre-grasp / grasp / lift -> ruckig trajectories -> execute in
MuJoCo -> verify (object lifted >= 10 cm and held between the pads) -> park the object -> re-observe.
The round stops when the table is clear, when the planner has no grasp left, or after 2 failures in a row.
"""

from __future__ import annotations

import contextlib
import dataclasses
import math
import time
from collections.abc import Callable
from dataclasses import asdict, dataclass, field

import numpy as np

from pipelines._cli import PipelineError
from pipelines.planners import GRIPPER_MAX_OPENING_M, GraspPose, make_planner
from robot.ik import top_down_quat
from scenes.camera import Camera, RgbdFrame
from scenes.scene import CAMERA_NAME, IMAGE_SIZE, SCENES, Scene, build_scene, check_scene_name

PRE_GRASP_HEIGHT_M = 0.12  # [m] above the grasp, approach from here
LIFT_HEIGHT_M = 0.15  # [m] lift above the grasp
LIFT_SUCCESS_M = 0.10  # [m] the object must rise at least this much
OBSERVE_Q = (-math.pi / 2, -math.pi / 4, 0.0, -3 * math.pi / 4, 0.0, math.pi / 2, math.pi / 4)  # out of view


@dataclass
class RoundConfig:
    scene: str = "clutter"  # registered scene name
    planner: str = "ranet"  # ranet | ranet-raw | oracle | naive (pipelines.planners.PLANNERS)
    seed: int = 0  # the round's seed: scene, objects and planner randomness
    objects: int | None = None  # number of objects (default: the scene's)
    objects_dir: str | None = None  # folder of .obj/.stl meshes to use as objects
    object_scale: float = 1.0  # scale of the user meshes
    checkpoint: str | None = None  # RANET checkpoint (default: the shipped one)
    max_failures_in_a_row: int = 2
    max_attempts: int | None = None  # default: 2 x objects + 2
    speed_fraction: float = 0.6  # fraction of the Panda's velocity/acceleration/jerk limits

    def __post_init__(self):
        check_scene_name(self.scene)
        if self.objects is not None and (isinstance(self.objects, bool) or int(self.objects) < 1):
            raise PipelineError(f"--objects must be a positive integer, got {self.objects}")
        if self.object_scale <= 0:
            raise PipelineError(f"--object-scale must be positive, got {self.object_scale}")
        if not 0 < self.speed_fraction <= 1:
            raise PipelineError(f"speed fraction must be in (0, 1], got {self.speed_fraction}")

    @property
    def n_objects(self) -> int:
        return int(self.objects) if self.objects is not None else SCENES[self.scene]["objects"]


@dataclass
class Attempt:
    index: int
    success: bool
    reason: str  # '' on success, else: unreachable | collision | missed | slipped | unstable
    object: str | None = None  # body name of the object held (or targeted)
    shape: str | None = None
    grasp: dict | None = None  # chosen GraspPose as a dict
    candidates_tried: int = 0
    timings: dict = field(default_factory=dict)  # [s] render, inference, ik, plan, sim, total

    def line(self) -> str:
        res = "success" if self.success else f"failure ({self.reason})"
        t = self.timings
        return (
            f"attempt {self.index}: {res:<22} object={self.object or '-'}"
            f" shape={self.shape or '-'} tried={self.candidates_tried}"
            f" t={t.get('total', 0):.2f}s (render {t.get('render', 0):.2f}, infer {t.get('inference', 0):.2f},"
            f" ik {t.get('ik', 0):.2f}, plan {t.get('plan', 0):.2f}, sim {t.get('sim', 0):.2f})"
        )


@dataclass
class RoundResult:
    scene: str
    planner: str
    seed: int
    objects: int
    attempts: list[Attempt]
    removed: int
    stop_reason: str
    wall_s: float
    sim_s: float
    shapes: list[str] = field(default_factory=list)

    @property
    def successes(self) -> int:
        return sum(a.success for a in self.attempts)

    def to_dict(self) -> dict:
        d = asdict(self)
        d["successes"] = self.successes
        return d

    def summary_line(self) -> str:
        n = len(self.attempts)
        rate = self.successes / n if n else 0.0
        return (
            f"round seed={self.seed}: {self.successes}/{n} grasps succeeded ({100 * rate:.0f}%),"
            f" {self.removed}/{self.objects} objects cleared, stop: {self.stop_reason},"
            f" wall {self.wall_s:.1f}s, sim {self.sim_s:.1f}s"
        )


def _pose_dict(g: GraspPose) -> dict:
    return {"position": [float(x) for x in g.position], "yaw": float(g.yaw), "width_m": float(g.width_m),
            "quality": float(g.quality), **{k: float(v) for k, v in g.image.items()}}


def _openings(width_m: float) -> list[float]:
    """Openings [m] to try for a grasp, narrowest first: as planned, 1.5 cm wider, fully open."""
    return sorted({float(width_m), min(float(width_m) + 0.015, GRIPPER_MAX_OPENING_M), GRIPPER_MAX_OPENING_M})


class Round:
    """Executes one round; ``recorder`` (optional) receives frames, steps and attempts for logging."""

    def __init__(self, cfg: RoundConfig, recorder=None, planner=None, scene: Scene | None = None):
        from robot.controller import ArmController
        from robot.ik import IKSolver

        self.cfg = cfg
        self.rng = np.random.default_rng(cfg.seed)
        self.scene: Scene = scene if scene is not None else build_scene(
            cfg.scene, self.rng, n_objects=cfg.n_objects, objects_dir=cfg.objects_dir,
            object_scale=cfg.object_scale,
        )
        self.camera = Camera(self.scene.model, CAMERA_NAME, IMAGE_SIZE, IMAGE_SIZE)
        self.arm = ArmController(self.scene.model, self.scene.data)
        self.ik = IKSolver()
        self.planner = planner if planner is not None else make_planner(cfg.planner, cfg.checkpoint)
        self.recorder = recorder
        self.infeasible = ""  # why the last observation gave no executable grasp
        self.viewer = None  # a mujoco.viewer handle, synced while the physics steps
        self._steps = 0
        self.arm.set_q(np.asarray(OBSERVE_Q))  # out of the camera's view

    # -- helpers ---------------------------------------------------------------------------------------
    def _on_step(self, data) -> None:
        if self.recorder is not None:
            self.recorder.step(data)
        if self.viewer is not None:
            self._steps += 1
            if self._steps % 16 == 0:  # ~30 Hz of simulated time at 2 ms steps
                self.viewer.sync()

    def _move(self, q_target, t: dict) -> bool:
        from robot.trajectory import plan_joint_trajectory

        t0 = time.perf_counter()
        traj = plan_joint_trajectory(self.arm.q(), np.asarray(q_target), speed_fraction=self.cfg.speed_fraction,
                                     dt=self.scene.model.opt.timestep)
        t["plan"] += time.perf_counter() - t0
        t0 = time.perf_counter()
        res = self.arm.execute(traj, on_step=self._on_step)
        t["sim"] += time.perf_counter() - t0
        return bool(res.ok)

    def _gripper(self, fn, t: dict, *args):
        """Run a controller method that steps physics, accounting its sim and wall time."""
        t0 = time.perf_counter()
        out = fn(*args, on_step=self._on_step)
        t["sim"] += time.perf_counter() - t0
        return out

    def observe(self) -> RgbdFrame:
        frame = self.camera.render(self.scene.data)
        if self.recorder is not None:
            self.recorder.frame(frame, self.scene.data)
        return frame

    # -- the loop ------------------------------------------------------------------------------------
    def run(self, on_attempt: Callable[[Attempt], None] | None = None) -> RoundResult:
        cfg = self.cfg
        wall0 = time.perf_counter()
        sim0 = float(self.scene.data.time)
        attempts: list[Attempt] = []
        fails = 0
        max_attempts = cfg.max_attempts or 2 * cfg.n_objects + 2
        stop = "max attempts"
        while len(attempts) < max_attempts:
            if not self.scene.remaining():
                stop = "table clear"
                break
            att = self.attempt(len(attempts))
            if att is None:
                stop = f"no feasible grasp ({self.infeasible})" if self.infeasible else "no grasp left"
                break
            attempts.append(att)
            if self.recorder is not None:
                self.recorder.attempt(att)
            if on_attempt:
                on_attempt(att)
            fails = 0 if att.success else fails + 1
            if att.reason == "unstable":
                stop = "simulation unstable"
                break
            if fails >= cfg.max_failures_in_a_row:
                stop = f"{fails} failures in a row"
                break
        else:
            if not self.scene.remaining():
                stop = "table clear"
        removed = sum(o.removed for o in self.scene.objects)
        return RoundResult(cfg.scene, cfg.planner, cfg.seed, len(self.scene.objects), attempts, removed, stop,
                           time.perf_counter() - wall0, float(self.scene.data.time) - sim0,
                           [o.spec.shape for o in self.scene.objects])

    def attempt(self, index: int) -> Attempt | None:
        """One observe-plan-execute-verify cycle; None when no candidate grasp is reachable and collision-free."""
        t = {"render": 0.0, "inference": 0.0, "ik": 0.0, "plan": 0.0, "sim": 0.0}
        t_start = time.perf_counter()
        t0 = time.perf_counter()
        frame = self.observe()
        t["render"] += time.perf_counter() - t0
        t0 = time.perf_counter()
        candidates = self.planner.plan(frame, self.scene, self.rng)
        t["inference"] += time.perf_counter() - t0
        if not candidates:
            return None
        if self.recorder is not None:
            maps = getattr(self.planner, "last_maps", None)
            if maps is not None:
                self.recorder.maps(maps.quality, maps.angle, maps.width_px)
            self.recorder.candidates(candidates)
        q_obs = self.arm.q()
        chosen = None
        rejected: dict[str, int] = {}
        tried = 0
        for g in candidates:
            tried += 1
            t0 = time.perf_counter()
            pre, yaw = self.ik.solve_top_down(g.position + [0, 0, PRE_GRASP_HEIGHT_M], g.yaw, q_init=q_obs)
            quat = top_down_quat(yaw)
            grasp = self.ik.solve(g.position, quat, q_init=pre.q) if pre.success else pre
            lift = self.ik.solve(g.position + [0, 0, LIFT_HEIGHT_M], quat, q_init=grasp.q) if grasp.success else grasp
            t["ik"] += time.perf_counter() - t0
            if not (pre.success and grasp.success and lift.success):
                rejected["unreachable"] = rejected.get("unreachable", 0) + 1
                continue
            # A predicted opening a few mm too narrow puts the open fingers into the object: widen before giving up.
            opening = next((w for w in _openings(g.width_m) if not self.arm.in_collision(grasp.q, w)), None)
            if opening is None:
                rejected["collision"] = rejected.get("collision", 0) + 1
                continue
            chosen = (dataclasses.replace(g, width_m=opening), pre.q, grasp.q, lift.q)
            break
        if chosen is None:
            self.infeasible = f"{tried} candidates: " + ", ".join(f"{n} {k}" for k, n in sorted(rejected.items()))
            return None
        g, q_pre, q_grasp, q_lift = chosen
        att = Attempt(index, False, "", grasp=_pose_dict(g), candidates_tried=tried, timings=t)
        self._gripper(self.arm.move_gripper, t, g.width_m, 0.5)
        ok = self._move(q_pre, t)
        ok = ok and self._move(q_grasp, t)
        heights = {o.body_name: float(self.scene.data.xpos[o.body_id][2]) for o in self.scene.objects}
        if ok:
            self._gripper(self.arm.close_gripper, t)
            ok = self._move(q_lift, t)
        if ok:
            self._gripper(self.arm.hold, t, 0.3)
        if not ok or not self.arm.stable():
            att.reason = "unstable"
            t["total"] = time.perf_counter() - t_start
            att.timings = t
            return att
        held = self._held_object()
        if held is None:
            att.reason = "missed"
        else:
            att.object, att.shape = held.body_name, held.spec.shape
            rise = float(self.scene.data.xpos[held.body_id][2]) - heights[held.body_name]
            if rise >= LIFT_SUCCESS_M:
                att.success = True
                self.scene.park(held)
                if self.recorder is not None:
                    self.recorder.state_reset(self.scene.data)
            else:
                att.reason = "slipped"
        self._gripper(self.arm.open_gripper, t)
        self._move(q_obs, t)
        t["total"] = time.perf_counter() - t_start
        att.timings = t
        return att

    def _held_object(self):
        for body in self.arm.pad_contacts():
            obj = self.scene.object_by_body(body)
            if obj is not None and not obj.removed:
                return obj
        return None

    def close(self) -> None:
        self.camera.close()


def run_round(
    cfg: RoundConfig, recorder=None, on_attempt=None, planner=None, scene: Scene | None = None,
    log_path: str | None = None, viewer: bool = False,
) -> RoundResult:
    """Build the scene for ``cfg`` (or use ``scene``) and run one closed-loop round.

    With ``log_path`` the round is recorded to that MCAP file (see :mod:`pipelines.episode_log`); with
    ``viewer`` the passive MuJoCo viewer shows it (needs a display).
    """
    rnd = Round(cfg, recorder=recorder, planner=planner, scene=scene)
    with contextlib.ExitStack() as stack:
        stack.callback(rnd.close)
        if viewer:
            import mujoco.viewer

            rnd.viewer = stack.enter_context(mujoco.viewer.launch_passive(rnd.scene.model, rnd.scene.data))
        if log_path is not None:
            from pipelines.episode_log import EpisodeRecorder, round_metadata

            rnd.recorder = stack.enter_context(
                EpisodeRecorder(log_path, rnd.scene.model, rnd.scene.data, round_metadata(cfg))
            )
        return rnd.run(on_attempt=on_attempt)


def log_file_name(cfg: RoundConfig) -> str:
    """Default MCAP file name of a round: ``<scene>_<planner>_seed<seed>.mcap``."""
    return f"{cfg.scene}_{cfg.planner}_seed{cfg.seed}.mcap"
