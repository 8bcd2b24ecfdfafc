"""The closed-loop pick round as a Gymnasium environment: one step is one grasp attempt of the round.

``reset(seed=S)`` builds the round that ``python -m pipelines.pick --seed S`` (and ``evaluate``'s round of seed S)
builds — the same scene, objects and settling — and returns its first observation. ``step(action)`` hands the
agent's grasp to the round's own :meth:`~pipelines.picking.round.Round.act`, the code every ``pick`` and
``evaluate`` attempt runs once its planner has spoken: the failed-grasp memory, IK for pre-grasp, grasp and lift,
the collision check, the ruckig trajectories, execution in MuJoCo, the verification, then the object parked (or
binned) and the arm back at the observation pose. The round's stop rules (:class:`~pipelines.picking.round.
StopRules`) end the episode.

A grasp the round would not execute (it repeats a failed grasp while nothing moved, no IK solution, the open
fingers collide, a pixel not above the table) is *rejected*: reward 0, nothing moves, the same observation comes
back and ``info["rejected_in_a_row"]`` counts it, as the loop goes on to its planner's next candidate. Rejected
actions are not attempts; ``max_rejected`` of them in a row on one observation truncate the round.
"""

from __future__ import annotations

import dataclasses
import os
import time

import gymnasium
import numpy as np
from gymnasium import spaces

from pipelines.envs.actions import ACTIONS, PIXEL, action_kind, is_no_grasp
from pipelines.envs.errors import EnvError
from pipelines.picking.config import PLACES, RoundConfig
from pipelines.picking.execute import new_timings
from pipelines.picking.planners import fill_depth_or_raise
from pipelines.picking.results import Attempt, NoGrasp, RoundResult
from pipelines.picking.round import Round, StopRules
from scenes.camera import RgbdFrame
from scenes.scene import IMAGE_SIZE

POLICY_PLANNER = "pipelines.envs.pick_env:PolicyPlanner"  # the rounds' planner name: the agent plans
MAX_REJECTED = 1024  # rejected actions in a row on one observation that truncate a round (the RANET planner
# proposes a few hundred candidates at most, and the loop tries them all before it gives up)
MAX_DEPTH_M = 10.0  # [m] upper bound of the depth space (the overhead camera sees the table at about 0.7 m)


class PolicyPlanner:
    """The planner of an environment's round: none, the agent's action is the plan (``Round.act``)."""

    name = "policy"
    privileged = False

    def __init__(self, round_cfg=None):
        self.round_cfg = round_cfg

    def plan(self, frame, view, rng):
        raise EnvError("in pipelines.envs the agent plans: its action is the grasp (env.step(action))")


def observation_space(image_size: int = IMAGE_SIZE) -> spaces.Dict:
    """RGB (uint8 HxWx3), z-depth [m] (float32 HxW, 0 = no reading), intrinsics K (3x3) and camera pose
    T_world_cam (4x4, the optical frame: x right, y down, z forward)."""
    n = int(image_size)
    return spaces.Dict({
        "rgb": spaces.Box(0, 255, (n, n, 3), np.uint8),
        "depth": spaces.Box(0.0, MAX_DEPTH_M, (n, n), np.float32),
        "K": spaces.Box(0.0, 1e5, (3, 3), np.float64),
        "T_world_cam": spaces.Box(-10.0, 10.0, (4, 4), np.float64),
    })


class PickEnv(gymnasium.Env):
    """One closed-loop round per episode; ``action`` ``pixel`` (RanetPick-v0) or ``world`` (RanetPickWorld-v0).

    The scene options are ``pick``'s (:class:`~pipelines.picking.RoundConfig`); ``place`` defaults to ``park``
    (evaluate's, the protocol's removal: ``pick --seed S --place park`` is the same round). ``timings=False``
    leaves the wall-clock timings out of ``info``, which then repeats exactly (gymnasium's ``check_env``
    compares infos exactly).
    """

    metadata = {"render_modes": ["rgb_array"], "render_fps": 1}

    def __init__(self, scene: str = "pile", action: str = PIXEL, objects: int | None = None,
                 families: str | None = None, objects_dir: str | None = None, object_scale: float = 1.0,
                 depth_noise: str = "none", place: str = "park", collision_check: str | None = None,
                 max_attempts: int | None = None, max_failures_in_a_row: int = 2, speed_fraction: float = 0.6,
                 max_rejected: int = MAX_REJECTED, timings: bool = True, render_mode: str | None = None):
        if not os.environ.get("DISPLAY"):  # MuJoCo reads MUJOCO_GL when first imported; headless needs EGL
            os.environ.setdefault("MUJOCO_GL", "egl")
        if action not in ACTIONS:
            raise EnvError(f"unknown action {action!r}; valid actions: {', '.join(ACTIONS)}")
        if place not in PLACES:
            raise EnvError(f"unknown place {place!r}; valid: {', '.join(PLACES)}")
        if render_mode is not None and render_mode not in self.metadata["render_modes"]:
            raise EnvError(f"unknown render_mode {render_mode!r}; valid: {', '.join(self.metadata['render_modes'])}")
        if isinstance(max_rejected, bool) or not isinstance(max_rejected, int) or max_rejected < 1:
            raise EnvError(f"max_rejected must be an integer >= 1, got {max_rejected!r}")
        if isinstance(max_failures_in_a_row, bool) or not isinstance(max_failures_in_a_row, int) \
                or max_failures_in_a_row < 1:
            raise EnvError(f"max_failures_in_a_row must be an integer >= 1, got {max_failures_in_a_row!r}")
        if max_attempts is not None and (isinstance(max_attempts, bool) or not isinstance(max_attempts, int)
                                         or max_attempts < 1):
            raise EnvError(f"max_attempts must be an integer >= 1 or None, got {max_attempts!r}")
        self.template = RoundConfig(  # checks the scene options as pick does (unknown scene: valid ones named)
            scene=scene, planner=POLICY_PLANNER, seed=0, objects=objects, objects_dir=objects_dir,
            object_scale=object_scale, families=families, depth_noise=depth_noise, place=place,
            collision_check=collision_check, max_failures_in_a_row=max_failures_in_a_row, max_attempts=max_attempts,
            speed_fraction=speed_fraction)
        self.actions = action_kind(action)
        self.action_space = self.actions.space
        self.observation_space = observation_space()
        self.max_rejected = max_rejected
        self.timings = bool(timings)
        self.render_mode = render_mode
        self._round: Round | None = None
        self._frame: RgbdFrame | None = None

    # -- gymnasium API ---------------------------------------------------------------------------------------
    def reset(self, *, seed: int | None = None, options: dict | None = None):
        """A new round: of seed ``seed`` (``pick --seed``), else of a seed drawn from the environment's generator
        (``info["seed"]`` names it)."""
        super().reset(seed=seed)
        if options:
            raise EnvError(f"reset takes no options, got {sorted(options)}: give the scene options to "
                           "gymnasium.make / PickEnv")
        round_seed = int(seed) if seed is not None else int(self.np_random.integers(0, 2**31 - 1))
        self._close_round()
        cfg = dataclasses.replace(self.template, seed=round_seed)
        self._round = Round(cfg, planner=PolicyPlanner(cfg))
        self._rules = StopRules(cfg)
        self._attempts: list[Attempt] = []
        self._stop = ""
        self._wall0 = time.perf_counter()
        self._sim0 = float(self._round.scene.data.time)
        self._observe()
        return self._obs(), self._info(reset=True)

    def step(self, action):
        if self._round is None:
            raise EnvError("call reset() before step()")
        if self._stop:
            raise EnvError(f"the round is over ({self._stop}): call reset()")
        self._t["inference"] += time.perf_counter() - self._handed_at  # the agent's time on this observation
        action = self._check(action)
        stop = self._rules.before_attempt(self._round.scene)  # e.g. every object fell off while settling
        if stop is None and is_no_grasp(action):
            stop = NoGrasp(self._rejected_n, dict(self._rejected)).reason()
        if stop is not None:
            return self._end(stop, None)
        if self._filled is None:
            self._filled = fill_depth_or_raise(self._frame.depth)
        plan = self.actions.plan(action, self._frame, self._filled)
        out = self._round.act(len(self._attempts), self._frame, plan, self._t, self._t_start)
        if isinstance(out, NoGrasp):  # rejected: nothing moved, the same observation again
            why = next(iter(out.rejected))
            self._rejected_n += 1
            self._rejected[why] = self._rejected.get(why, 0) + 1
            if self._rejected_n >= self.max_rejected:
                self._stop = f"{self._rejected_n} actions in a row rejected"
                return self._obs(), 0.0, False, True, self._info(reason=why)
            self._handed_at = time.perf_counter()
            return self._obs(), 0.0, False, False, self._info(reason=why)
        out.candidates_tried = self._rejected_n + 1  # as the loop counts them: the agent's tries on this frame
        self._attempts.append(out)
        stop = self._rules.after_attempt(out) or self._rules.before_attempt(self._round.scene)
        return self._end(stop, out) if stop else self._next(out)

    def render(self):
        if self.render_mode == "rgb_array" and self._frame is not None:
            return self._frame.rgb.copy()
        return None

    def close(self):
        self._close_round()
        super().close()

    # -- the round -------------------------------------------------------------------------------------------
    def round_result(self) -> RoundResult:
        """The round so far as ``pick``/``evaluate`` record it (``stop_reason`` empty while it goes on)."""
        if self._round is None:
            raise EnvError("call reset() before round_result()")
        return self._round.result(list(self._attempts), self._stop, time.perf_counter() - self._wall0,
                                  float(self._round.scene.data.time) - self._sim0)

    @property
    def round(self) -> Round | None:
        """The running :class:`~pipelines.picking.round.Round` (its scene, arm and executor)."""
        return self._round

    def _observe(self) -> None:
        """Render the observation of the next attempt, as the loop does at the start of each attempt."""
        t0 = time.perf_counter()
        self._frame = self._round.observe()
        self._t = new_timings()
        self._t["render"] = time.perf_counter() - t0
        self._t_start = t0
        self._filled = None
        self._rejected_n = 0
        self._rejected: dict[str, int] = {}
        self._handed_at = time.perf_counter()

    def _next(self, att: Attempt):
        self._observe()
        return self._obs(), float(att.success), False, False, self._info(att)

    def _end(self, stop: str, att: Attempt | None):
        self._stop = stop
        if att is not None:
            self._rejected_n = 0
            if stop != "simulation unstable":  # the scene as the round left it
                self._frame = self._round.observe()
        reward = float(att.success) if att is not None else 0.0
        return self._obs(), reward, True, False, self._info(att)

    def _check(self, action) -> np.ndarray:
        a = np.asarray(action, dtype=np.float64)
        if a.shape != self.action_space.shape or not np.all(np.isfinite(a)) or not self.action_space.contains(a):
            lo, hi = self.action_space.low, self.action_space.high
            bounds = ", ".join(f"{n} in [{lo[i]:.4g}, {hi[i]:.4g}]" for i, n in enumerate(self.actions.names))
            raise EnvError(f"action {np.array2string(np.asarray(action), precision=4)} is not in the "
                           f"{self.actions.name} action space ({bounds})")
        return a

    def _obs(self) -> dict:
        f = self._frame
        return {"rgb": f.rgb.copy(), "depth": f.depth.astype(np.float32, copy=True), "K": f.K.copy(),
                "T_world_cam": f.T_world_cam.copy()}

    def _info(self, att: Attempt | None = None, reason: str | None = None, reset: bool = False) -> dict:
        rnd = self._round
        info = {
            "seed": int(rnd.cfg.seed),
            "executed": att is not None,  # an attempt ran (False: reset, a rejected action, the end of the round)
            "success": bool(att is not None and att.success),
            "reason": str(att.reason) if att is not None else (reason or ""),  # failure, or why it was rejected
            "diagnosis": att.diagnosis if att is not None else "",
            "object": (att.object or "") if att is not None else "",  # what the attempt is counted for
            "shape": (att.shape or "") if att is not None else "",
            "attribution": att.attribution if att is not None else "",
            "attempts": len(self._attempts),
            "successes": sum(a.success for a in self._attempts),
            "removed": sum(o.removed for o in rnd.scene.objects),
            "rejected_in_a_row": self._rejected_n,  # actions rejected on this observation so far
            "stop": self._stop,  # why the round ended ('' while it goes on)
            "arm_q_rad": np.asarray(rnd.arm.q(), dtype=np.float64).copy(),  # the arm's joints at this observation
        }
        if reset:
            info["objects"] = len(rnd.scene.objects)
        if self.timings:
            t = att.timings if att is not None else {**self._t, "total": time.perf_counter() - self._t_start}
            info["timings"] = {k: float(v) for k, v in t.items()}  # [s] render, inference, ik, plan, sim, total
        return info

    def _close_round(self) -> None:
        if self._round is not None:
            self._round.close()
            self._round = None
