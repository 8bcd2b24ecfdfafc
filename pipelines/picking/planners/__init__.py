"""Grasp planners that share one harness, one module each: ``oracle`` (true object poses: a ceiling), ``naive``
(highest point, random angle: the floor), ``ranet`` / ``ranet-raw`` / ``ranet-dense`` (the network; the last looks
harder where the critic is unsure, :mod:`~pipelines.picking.planners.dense`) and the look-ahead ceilings
``sim-oracle`` / ``ranet-lookahead`` (:mod:`~pipelines.picking.planners.sim_oracle`); what they share is in
:mod:`~pipelines.picking.planners.base`, the registry (:func:`make_planner`) here.

Every planner maps an observation to a :class:`PlanResult`: world-frame top-down grasps, best first, plus
what it saw (the network's maps) and why candidates were dropped. A planner of your own is any object with
``name`` and ``plan(frame, world, rng) -> PlanResult`` (the :class:`Planner` protocol), given as
``--planner package.module:factory``.

What a planner may know (``docs/protocol.md``): a network planner (``privileged = False``, the default of a
planner of your own) gets the RGB-D frame and a :class:`~pipelines.picking.information.PlannerView` (table
plane, workspace, the arm's joints), never the simulator; a privileged planner (``privileged = True``: the
:data:`CEILINGS`) gets a :class:`~pipelines.picking.information.SimulatorWorld` (the Scene and the round's
executor, passed explicitly at every call) and its figures are ceilings.
"""

from __future__ import annotations

import importlib
import inspect
import os

from pipelines.picking.errors import PickingError
from pipelines.picking.information import collision_rule
from pipelines.picking.planners.base import GraspPose, Planner, PlanResult, fill_depth_or_raise
from pipelines.picking.planners.dense import DenseRanetPlanner
from pipelines.picking.planners.naive import NaivePlanner, workspace_mask
from pipelines.picking.planners.oracle import OraclePlanner
from pipelines.picking.planners.ranet import RanetPlanner, refine_grasp
from pipelines.picking.planners.sim_oracle import RanetLookaheadPlanner, SimOraclePlanner

__all__ = ["CEILINGS", "CRITIC_PLANNERS", "PLANNERS", "DenseRanetPlanner", "GraspPose", "NaivePlanner",
           "OraclePlanner", "PlanResult", "Planner", "RanetLookaheadPlanner", "RanetPlanner", "SimOraclePlanner",
           "check_planner_name", "fill_depth_or_raise", "make_planner", "refine_grasp", "resolve_calibrator",
           "resolve_critic",
           "workspace_mask"]

# ranet-raw: the network's grasps as they are, unrefined; ranet-dense: ranet plus a grid of grasps over every object
# pixel where few candidates convince the critic; sim-oracle: the oracle's and the network's candidates looked ahead
# in a copy of the world; ranet-lookahead: the network's own candidates looked ahead (ceilings)
PLANNERS = ("ranet", "ranet-raw", "ranet-dense", "oracle", "sim-oracle", "ranet-lookahead", "naive")
# The privileged planners (they read the simulator): every table labels their figures as ceilings
CEILINGS = ("oracle", "sim-oracle", "ranet-lookahead")
CRITIC_PLANNERS = ("ranet", "ranet-raw", "ranet-dense")  # planners whose candidates a grasp critic orders


def resolve_critic(planner: str, critic: str | None) -> str | None:
    """The critic a planner uses: ``critic`` if given, the shipped one (``ranet.critic.DEFAULT_CRITIC``) by default
    for :data:`CRITIC_PLANNERS`, None for ``none`` and for every other planner."""
    from ranet.critic import DEFAULT_CRITIC, NO_CRITIC

    if planner not in CRITIC_PLANNERS or critic == NO_CRITIC:
        return None
    if critic is None:
        return DEFAULT_CRITIC if os.path.isfile(DEFAULT_CRITIC) else None
    return critic


def resolve_calibrator(planner: str, critic: str | None, calibrator: str | None) -> str | None:
    """The calibrator a planner's recorded quality goes through: ``calibrator`` if given, the shipped one
    (``ranet.calibrator.DEFAULT_CALIBRATOR``) by default where a critic orders the candidates, None for ``none``,
    without a critic and for every other planner."""
    from ranet.calibrator import DEFAULT_CALIBRATOR, NO_CALIBRATOR

    if resolve_critic(planner, critic) is None or calibrator == NO_CALIBRATOR:
        return None
    if calibrator is None:
        return DEFAULT_CALIBRATOR if os.path.isfile(DEFAULT_CALIBRATOR) else None
    return calibrator


def check_planner_name(name: str) -> str:
    """``name`` if it is a registered planner or a ``module:factory`` path, else a :class:`PickingError`."""
    if name in PLANNERS or (isinstance(name, str) and name.count(":") == 1 and all(name.split(":"))):
        return name
    raise PickingError(f"unknown planner {name!r}; valid planners: {', '.join(PLANNERS)} (or module:factory)")


def make_planner(name: str, checkpoint=None, round_cfg=None, runtime: str | None = None) -> Planner:
    """The planner called ``name``; ``module:factory`` imports ``factory`` and calls ``factory(round_cfg)``
    (the round's :class:`~pipelines.picking.RoundConfig`: seed, checkpoint, scene...)."""
    check_planner_name(name)
    runtime = runtime if runtime is not None else getattr(round_cfg, "runtime", None)
    if name == "oracle":
        return OraclePlanner()
    if name == "naive":
        return NaivePlanner()
    critic = resolve_critic(name, getattr(round_cfg, "critic", None))
    cal = resolve_calibrator(name, getattr(round_cfg, "critic", None), getattr(round_cfg, "calibrator", None))
    if name == "ranet":
        return RanetPlanner(checkpoint, runtime=runtime, critic=critic, calibrator=cal)
    if name == "ranet-raw":
        return RanetPlanner(checkpoint, refine=False, runtime=runtime, critic=critic, calibrator=cal)
    if name == "ranet-dense":
        return DenseRanetPlanner(checkpoint, runtime=runtime, critic=critic, calibrator=cal)
    if name == "sim-oracle":
        return SimOraclePlanner(checkpoint, runtime=runtime)
    if name == "ranet-lookahead":
        return RanetLookaheadPlanner(checkpoint, runtime=runtime)
    return _factory_planner(name, round_cfg)


def _factory_planner(name: str, round_cfg):
    """The planner that ``module:factory`` returns for ``round_cfg``, checked to be one."""
    module, attr = name.split(":")
    if not all(part.isidentifier() for part in module.split(".")):
        raise PickingError(f"cannot load planner {name!r}: {module!r} is not a module path (package.module)")
    try:
        factory = getattr(importlib.import_module(module), attr)
    except (ImportError, AttributeError) as exc:
        raise PickingError(f"cannot load planner {name!r}: {exc}") from None
    if not callable(factory):
        raise PickingError(f"planner {name!r} is a {type(factory).__name__}, not a factory "
                           "(a callable taking the round config)")
    try:
        inspect.signature(factory).bind(round_cfg)
    except TypeError:
        raise PickingError(f"planner factory {name!r} does not take one argument (the round config)") from None
    except ValueError:  # no signature to check (some builtins): call it and see
        pass
    planner = factory(round_cfg)
    if not (callable(getattr(planner, "plan", None)) and hasattr(planner, "name")):
        raise PickingError(f"planner factory {name!r} returned a {type(planner).__name__}, not a planner "
                           "(an object with name and plan(frame, world, rng))")
    collision_rule(getattr(round_cfg, "collision_check", None), planner)  # a privileged one checks in the simulator
    return planner
