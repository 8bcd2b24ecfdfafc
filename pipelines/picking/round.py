"""One closed-loop round, shared by ``pipelines.pick`` and ``pipelines.evaluate``: how one pick attempt works.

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
from dataclasses import dataclass, field

import numpy as np

from pipelines.picking.config import RoundConfig, log_file_name
from pipelines.picking.planners import GraspPose, PlanResult, make_planner
from pipelines.picking.protocol import LIFT_HEIGHT_M, LIFT_SUCCESS_M, PRE_GRASP_HEIGHT_M, Failure, openings_to_try
from robot.ik import top_down_quat
from scenes.camera import Camera, RgbdFrame
from scenes.scene import CAMERA_NAME, IMAGE_SIZE, Scene, build_scene

__all__ = ["OBSERVE_Q", "Attempt", "NoGrasp", "Round", "RoundConfig", "RoundResult", "log_file_name", "run_round"]

OBSERVE_Q = (-math.pi / 2, -math.pi / 4, 0.0, -3 * math.pi / 4, 0.0, math.pi / 2, math.pi / 4)  # out of view


@dataclass
class Attempt:
    index: int
    success: bool
    reason: Failure | str  # '' on success, else a Failure
    object: str | None = None  # body name of the object held (or targeted)
    shape: str | None = None
    grasp: GraspPose | None = None  # the grasp executed (with the opening actually commanded)
    candidates_tried: int = 0
    timings: dict = field(default_factory=dict)  # [s] render, inference, ik, plan, sim, total

    def to_dict(self) -> dict:
        """The JSON form of episodes.jsonl and the logs' /events (the grasp as :meth:`GraspPose.to_dict`)."""
        d = {f.name: getattr(self, f.name) for f in dataclasses.fields(self)}
        d["reason"] = str(self.reason)
        d["grasp"] = None if self.grasp is None else self.grasp.to_dict()
        d["timings"] = dict(self.timings)
        return d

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
        d = {f.name: getattr(self, f.name) for f in dataclasses.fields(self)}
        d["attempts"] = [a.to_dict() for a in self.attempts]
        d["shapes"] = list(self.shapes)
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


@dataclass(frozen=True)
class NoGrasp:
    """An observation that gave no executable grasp: the round stops."""

    planned: int  # grasps the planner returned
    rejected: dict[str, int]  # why each was dropped (planner's and feasibility checks' reasons)

    def reason(self) -> str:
        if not self.planned:
            return "no grasp left"
        return f"no feasible grasp ({self.planned} candidates: " + ", ".join(
            f"{n} {k}" for k, n in sorted(self.rejected.items())) + ")"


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
        self.planner = planner if planner is not None else make_planner(cfg.planner, cfg.checkpoint, cfg)
        self.recorder = recorder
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
            if isinstance(att, NoGrasp):
                stop = att.reason()
                break
            attempts.append(att)
            if self.recorder is not None:
                self.recorder.attempt(att)
            if on_attempt:
                on_attempt(att)
            fails = 0 if att.success else fails + 1
            if att.reason == Failure.UNSTABLE:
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

    def attempt(self, index: int) -> Attempt | NoGrasp:
        """One observe-plan-execute-verify cycle; :class:`NoGrasp` when no candidate is reachable and collision-free."""
        t = {"render": 0.0, "inference": 0.0, "ik": 0.0, "plan": 0.0, "sim": 0.0}
        t_start = time.perf_counter()
        t0 = time.perf_counter()
        frame = self.observe()
        t["render"] += time.perf_counter() - t0
        t0 = time.perf_counter()
        plan: PlanResult = self.planner.plan(frame, self.scene, self.rng)
        t["inference"] += time.perf_counter() - t0
        candidates = plan.grasps
        if not candidates:
            return NoGrasp(0, dict(plan.rejected))
        if self.recorder is not None:
            if plan.maps is not None:
                self.recorder.maps(plan.maps.quality, plan.maps.angle, plan.maps.width_px)
            self.recorder.candidates(candidates)
        q_obs = self.arm.q()
        chosen = None
        rejected: dict[str, int] = dict(plan.rejected)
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
                rejected[Failure.UNREACHABLE.value] = rejected.get(Failure.UNREACHABLE.value, 0) + 1
                continue
            # A predicted opening a few mm too narrow puts the open fingers into the object: widen before giving up.
            opening = next((w for w in openings_to_try(g.width_m) if not self.arm.in_collision(grasp.q, w)), None)
            if opening is None:
                rejected[Failure.COLLISION.value] = rejected.get(Failure.COLLISION.value, 0) + 1
                continue
            chosen = (dataclasses.replace(g, width_m=opening), pre.q, grasp.q, lift.q)
            break
        if chosen is None:
            return NoGrasp(len(candidates), rejected)
        g, q_pre, q_grasp, q_lift = chosen
        att = Attempt(index, False, "", grasp=g, candidates_tried=tried, timings=t)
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
            att.reason = Failure.UNSTABLE
            t["total"] = time.perf_counter() - t_start
            att.timings = t
            return att
        held = self._held_object()
        if held is None:
            att.reason = Failure.MISSED
        else:
            att.object, att.shape = held.body_name, held.spec.shape
            rise = float(self.scene.data.xpos[held.body_id][2]) - heights[held.body_name]
            if rise >= LIFT_SUCCESS_M:
                att.success = True
                self.scene.park(held)
                if self.recorder is not None:
                    self.recorder.state_reset(self.scene.data)
            else:
                att.reason = Failure.SLIPPED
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
            from pipelines.recording.writer import EpisodeRecorder, round_metadata

            rnd.recorder = stack.enter_context(
                EpisodeRecorder(log_path, rnd.scene.model, rnd.scene.data, round_metadata(cfg))
            )
        return rnd.run(on_attempt=on_attempt)

