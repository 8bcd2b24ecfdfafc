"""Policies for the environments: a loop planner driven through them, and uniform random grasps.

:class:`PlannerPolicy` makes a planner of the loop (``ranet``, ``ranet-raw``, ``naive``, a ``module:factory`` of
your own; not a ceiling, which reads the simulator) an agent: it plans on each new observation and proposes its
candidates best first, the next one after each rejected action (``info["rejected_in_a_row"]``), and the no-grasp
action once none is left — the order in which the round tries them, so a planner that draws no random numbers
(``ranet``) plays through the environment the rounds that ``evaluate`` plays.
"""

from __future__ import annotations

import numpy as np

from pipelines.envs.actions import PIXEL, action_kind, no_grasp
from pipelines.envs.errors import EnvError
from pipelines.picking.information import is_privileged, planner_view
from pipelines.picking.round import OBSERVE_Q
from scenes.camera import RgbdFrame


def frame_of(obs: dict) -> RgbdFrame:
    """The :class:`~scenes.camera.RgbdFrame` of one environment observation."""
    return RgbdFrame(obs["rgb"], obs["depth"], obs["K"], obs["T_world_cam"])


class PlannerPolicy:
    """``planner`` as an agent of an environment whose actions are ``action`` (``pixel`` or ``world``);
    ``rng`` is what the planner draws from (the RANET planner draws nothing)."""

    def __init__(self, planner, rng: np.random.Generator, action: str = PIXEL):
        if is_privileged(planner):
            raise EnvError(f"planner {getattr(planner, 'name', planner)!r} reads the simulator (a ceiling); an "
                           "environment's agent gets only the observation")
        if not isinstance(rng, np.random.Generator):
            raise EnvError(f"rng must be a numpy.random.Generator, got {type(rng).__name__}")
        self.planner, self.rng = planner, rng
        self.kind = action_kind(action)
        self.grasps: list = []  # the candidates of the current observation, best first

    def __call__(self, obs: dict, info: dict) -> np.ndarray:
        """The action for ``obs``: candidate ``info["rejected_in_a_row"]`` of the plan made on it."""
        k = int(info.get("rejected_in_a_row", 0))
        if k == 0:  # a new observation (after reset, or after an executed attempt)
            view = planner_view(info.get("arm_q_rad", OBSERVE_Q))
            self.grasps = list(self.planner.plan(frame_of(obs), view, self.rng).grasps)
        if k >= len(self.grasps):
            return no_grasp(self.kind)
        return self.kind.action(self.grasps[k])


class RandomPolicy:
    """Uniform random grasps over the action space (never the no-grasp action), drawn from ``rng``."""

    def __init__(self, action_space, rng: np.random.Generator):
        if not isinstance(rng, np.random.Generator):
            raise EnvError(f"rng must be a numpy.random.Generator, got {type(rng).__name__}")
        self.low, self.high, self.rng = action_space.low, action_space.high, rng

    def __call__(self, obs: dict, info: dict) -> np.ndarray:
        a = self.rng.uniform(self.low, self.high)
        a[-1] = max(a[-1], 1e-3 * self.high[-1])  # a width of exactly 0 would be the no-grasp action
        return a
