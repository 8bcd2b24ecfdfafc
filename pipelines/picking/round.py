"""One closed-loop round, shared by ``pipelines.pick`` and ``pipelines.evaluate``: how one pick attempt works.

observe -> plan grasps (best first) -> IK for pre-grasp / grasp / lift -> ruckig trajectories -> execute in
MuJoCo -> verify (object lifted >= 10 cm and held between the pads) -> park the object -> re-observe.
The round stops when the table is clear, when the planner has no grasp left, or after 2 failures in a row.
What the planner is given and which collision check its candidates pass: :mod:`pipelines.picking.information`.
"""

from __future__ import annotations

import contextlib
import dataclasses
import math
import threading
import time
from collections.abc import Callable

import numpy as np

from pipelines.picking.config import RoundConfig, log_file_name
from pipelines.picking.execute import GraspExecutor, new_timings
from pipelines.picking.information import (
    OBSERVED,
    SimulatorWorld,
    collision_rule,
    is_privileged,
    network_frame,
    planner_view,
)
from pipelines.picking.memory import FailedGrasp
from pipelines.picking.observed_collision import ObservedCollision
from pipelines.picking.planners import PlanResult, make_planner
from pipelines.picking.protocol import Failure
from pipelines.picking.results import Attempt, NoGrasp, RoundResult
from scenes.camera import Camera, RgbdFrame
from scenes.noise import apply_depth_noise
from scenes.scene import CAMERA_NAME, IMAGE_SIZE, TABLE_TOP_Z, Scene, build_scene

__all__ = ["NOISE_STREAM", "OBSERVE_Q", "Attempt", "NoGrasp", "Round", "RoundConfig", "RoundResult", "StopRules",
           "log_file_name", "run_round"]

_INTERRUPT = threading.Event()  # set by request_interrupt(); honoured at the next physics step


def request_interrupt() -> None:
    """Ask the running round to stop at the next physics step (with KeyboardInterrupt), a point where the log,
    the renderer and the simulation are all consistent. ``pick`` calls it from its SIGINT handler."""
    _INTERRUPT.set()


NOISE_STREAM = 7  # the depth noise draws from Generator([seed, NOISE_STREAM])
OBSERVE_Q = (-math.pi / 2, -math.pi / 4, 0.0, -3 * math.pi / 4, 0.0, math.pi / 2, math.pi / 4)  # out of view


class StopRules:
    """When a round stops, counted as its attempts come: the table is clear, it made ``max_attempts`` (default
    2 x objects + 2), ``max_failures_in_a_row`` failed in a row, or the simulation went unstable. (A round also
    stops when its planner has no executable grasp left: :class:`NoGrasp`.) ``pipelines.envs`` applies the same."""

    def __init__(self, cfg: RoundConfig):
        self.max_attempts = cfg.max_attempts or 2 * cfg.n_objects + 2
        self.max_failures_in_a_row = cfg.max_failures_in_a_row
        self.attempts = 0  # attempts made
        self.fails = 0  # failed attempts in a row

    def before_attempt(self, scene: Scene) -> str | None:
        """Why the round stops before its next attempt (``table clear``, ``max attempts``), or None."""
        if not scene.remaining():
            return "table clear"
        if self.attempts >= self.max_attempts:
            return "max attempts"
        return None

    def after_attempt(self, att: Attempt) -> str | None:
        """Count ``att``; why the round stops after it (``simulation unstable``, ``N failures in a row``), or None."""
        self.attempts += 1
        self.fails = 0 if att.success else self.fails + 1
        if att.reason == Failure.UNSTABLE:
            return "simulation unstable"
        if self.fails >= self.max_failures_in_a_row:
            return f"{self.fails} failures in a row"
        return None


class Round:
    """Executes one round; ``recorder`` (optional) receives frames, steps and attempts for logging."""

    def __init__(self, cfg: RoundConfig, recorder=None, planner=None, scene: Scene | None = None):
        from robot.controller import ArmController
        from robot.ik import IKSolver

        self.cfg = cfg
        self.rng = np.random.default_rng(cfg.seed)
        self.noise_rng = np.random.default_rng([cfg.seed, NOISE_STREAM])  # its own stream: noise changes nothing else
        self.scene: Scene = scene if scene is not None else build_scene(
            cfg.scene, self.rng, n_objects=cfg.n_objects, objects_dir=cfg.objects_dir,
            object_scale=cfg.object_scale, families=cfg.families, bin=cfg.place == "bin",
        )
        self.camera = Camera(self.scene.model, CAMERA_NAME, IMAGE_SIZE, IMAGE_SIZE)
        self.arm = ArmController(self.scene.model, self.scene.data)
        self.outcomes: list[bool] = []  # whether each executed grasp of the round held (the planner's view has it)
        self.executor = GraspExecutor(self.scene, self.arm, IKSolver(), cfg.speed_fraction, on_step=self._on_step)
        self.planner = planner if planner is not None else make_planner(cfg.planner, cfg.checkpoint, cfg)
        collision_rule(cfg.collision_check, self.planner)  # a privileged planner takes no observed check
        self.recorder = recorder
        self.viewer = None  # a mujoco.viewer handle, synced while the physics steps
        self.failed: list[FailedGrasp] = []  # this round's failed grasps, not proposed again while nothing moved
        self._steps = 0
        self.arm.set_q(np.asarray(OBSERVE_Q))  # out of the camera's view

    @property
    def privileged(self) -> bool:
        """The planner reads the simulator (a ceiling); else it gets only what a network planner may know."""
        return is_privileged(self.planner)

    @property
    def collision_check(self) -> str:
        """``observed`` or ``simulator``: the check this round's candidates pass (``RoundConfig.collision_check``)."""
        return collision_rule(self.cfg.collision_check, self.planner)

    # -- helpers ---------------------------------------------------------------------------------------
    def _on_step(self, data) -> None:
        if _INTERRUPT.is_set():
            _INTERRUPT.clear()
            raise KeyboardInterrupt
        if self.recorder is not None:
            self.recorder.step(data)
        if self.viewer is not None:
            self._steps += 1
            if self._steps % 16 == 0:  # ~30 Hz of simulated time at 2 ms steps
                self.viewer.sync()

    def observe(self) -> RgbdFrame:
        """Render the camera; the depth the planner (and the log) gets carries the configured sensor noise."""
        frame = self.camera.render(self.scene.data)
        if self.cfg.depth_noise != "none":
            frame = dataclasses.replace(frame, depth=apply_depth_noise(frame.depth, self.cfg.depth_noise,
                                                                       self.noise_rng))
        if self.recorder is not None:
            self.recorder.frame(frame, self.scene.data)
        return frame

    # -- the loop ------------------------------------------------------------------------------------
    def run(self, on_attempt: Callable[[Attempt], None] | None = None) -> RoundResult:
        wall0 = time.perf_counter()
        sim0 = float(self.scene.data.time)
        attempts: list[Attempt] = []
        rules = StopRules(self.cfg)
        while (stop := rules.before_attempt(self.scene)) is None:
            att = self.attempt(len(attempts))
            if isinstance(att, NoGrasp):
                stop = att.reason()
                break
            attempts.append(att)
            if self.recorder is not None:
                self.recorder.attempt(att)
            if on_attempt:
                on_attempt(att)
            if (stop := rules.after_attempt(att)) is not None:
                break
        return self.result(attempts, stop, time.perf_counter() - wall0, float(self.scene.data.time) - sim0)

    def result(self, attempts: list[Attempt], stop: str, wall_s: float, sim_s: float) -> RoundResult:
        """The round's result once it stopped (``stop``: why) after ``attempts``, ``wall_s`` [s] of wall time and
        ``sim_s`` [s] of simulated time; with ``place="bin"`` it says where each object ended (and logs it)."""
        cfg = self.cfg
        removed = sum(o.removed for o in self.scene.objects)
        ended = self.where_objects_ended() if cfg.place == "bin" else []
        if ended and self.recorder is not None:
            self.recorder.objects_ended(ended)
        return RoundResult(cfg.scene, cfg.planner, cfg.seed, len(self.scene.objects), attempts, removed, stop,
                           wall_s, sim_s, [o.spec.shape for o in self.scene.objects], cfg.depth_noise, ended,
                           self.collision_check, self.privileged)

    def where_objects_ended(self) -> list[dict]:
        """Each object's final position [m] and place: ``bin``, ``table`` (still on it: not cleared, or dropped
        on the way) or ``floor``."""
        out = []
        for o in self.scene.objects:
            xyz = [round(float(v), 4) for v in self.scene.data.xpos[o.body_id]]
            where = "bin" if self.scene.in_bin(o) else ("table" if xyz[2] > TABLE_TOP_Z - 0.02 else "floor")
            out.append({"object": o.body_name, "shape": o.spec.shape, "position": xyz, "where": where})
        return out

    def attempt(self, index: int) -> Attempt | NoGrasp:
        """One observe-plan-execute-verify cycle; :class:`NoGrasp` when no candidate is reachable and collision-free."""
        t = new_timings()
        t_start = time.perf_counter()
        t0 = time.perf_counter()
        frame = self.observe()
        t["render"] += time.perf_counter() - t0
        t0 = time.perf_counter()
        plan = self.plan(frame)
        t["inference"] += time.perf_counter() - t0
        return self.act(index, frame, plan, t, t_start)

    def plan(self, frame: RgbdFrame) -> PlanResult:
        """The planner's grasps for ``frame``, given what it may know (:mod:`pipelines.picking.information`)."""
        if self.privileged:  # the world and this round's executor, whose world the look-ahead ceilings copy
            return self.planner.plan(frame, SimulatorWorld(self.scene, self.executor), self.rng)
        # the frame (no segmentation) and plain numbers: nothing of the simulator
        return self.planner.plan(network_frame(frame), planner_view(self.arm.q(), self.outcomes), self.rng)

    def act(self, index: int, frame: RgbdFrame, plan: PlanResult, t: dict, t_start: float) -> Attempt | NoGrasp:
        """The rest of attempt ``index`` once ``plan`` is made on ``frame``: the first candidate that passes the
        round's rules (not a repeated failure, reachable, collision-free) is executed, judged, then the object
        parked or binned and the arm sent back; :class:`NoGrasp` when none passes. ``t`` collects the timings [s]
        (``total`` from ``t_start``, a ``time.perf_counter()``). ``pipelines.envs`` calls it with the agent's grasp."""
        candidates = plan.grasps
        if not candidates:
            return NoGrasp(0, dict(plan.rejected))
        if self.recorder is not None:
            if plan.maps is not None:
                self.recorder.maps(plan.maps.quality, plan.maps.angle, plan.maps.width_px)
            self.recorder.candidates(candidates)
        q_obs = self.arm.q()
        rejected: dict[str, int] = dict(plan.rejected)
        skip = None if plan.verified else (
            lambda g: any(f.same_grasp(g) and not f.moved(frame) for f in self.failed))
        collides = ObservedCollision(frame).collides if self.collision_check == OBSERVED else None
        found = next(self.executor.motions(candidates, q_obs, t, rejected, skip, collides=collides), None)
        if found is None:
            return NoGrasp(len(candidates), rejected)
        index_in_plan, chosen = found
        if self.cfg.stop_below is not None and chosen.grasp.quality < self.cfg.stop_below:
            return NoGrasp(len(candidates), rejected, below=(float(chosen.grasp.quality), self.cfg.stop_below))
        tried = index_in_plan + 1
        att = Attempt(index, False, "", grasp=chosen.grasp, candidates_tried=tried, timings=t)
        out = self.executor.execute(chosen, t)
        self.outcomes.append(bool(out.success))
        att.reason, att.diagnosis = out.reason, out.diagnosis
        counted_for, att.attribution = out.attributed()
        if counted_for is not None:
            att.object, att.shape = counted_for.body_name, counted_for.spec.shape
        if out.reason == Failure.UNSTABLE:
            t["total"] = time.perf_counter() - t_start
            return att
        if out.success:
            att.success = True
            if self.cfg.place == "bin":  # judged at the lift, as in the protocol; then carried and released
                self.executor.place_in_bin(t)
                out.held.removed = True
            else:
                self.scene.park(out.held)
                if self.recorder is not None:
                    self.recorder.state_reset(self.scene.data)
        else:
            self.failed.append(FailedGrasp.of(chosen.grasp, frame))
        self.executor.release_and_return(q_obs, t)
        t["total"] = time.perf_counter() - t_start
        return att

    def close(self) -> None:
        self.camera.close()


def run_round(
    cfg: RoundConfig, recorder=None, on_attempt=None, planner=None, scene: Scene | None = None,
    log_path: str | None = None, viewer: bool = False,
) -> RoundResult:
    """Build the scene for ``cfg`` (or use ``scene``) and run one closed-loop round.

    With ``log_path`` the round is recorded to that MCAP file (see :mod:`pipelines.recording.writer`); with
    ``viewer`` the passive MuJoCo viewer shows it (needs a display), with the Franka Panda meshes where the
    ``panda-meshes`` extra is installed (on a display copy, :mod:`pipelines.picking.display`).
    """
    rnd = Round(cfg, recorder=recorder, planner=planner, scene=scene)
    with contextlib.ExitStack() as stack:
        stack.callback(rnd.close)
        if viewer:
            from pipelines.picking.display import open_viewer

            rnd.viewer = stack.enter_context(open_viewer(rnd.scene, cfg))
        if log_path is not None:
            from pipelines.recording.writer import EpisodeRecorder, round_metadata

            rnd.recorder = stack.enter_context(
                EpisodeRecorder(log_path, rnd.scene.model, rnd.scene.data, round_metadata(cfg))
            )
        return rnd.run(on_attempt=on_attempt)

