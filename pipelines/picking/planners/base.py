"""What every planner shares: the grasp it returns (:class:`GraspPose`), the result of one observation
(:class:`PlanResult`), the :class:`Planner` protocol a planner of your own follows, and the depth check every
image planner starts with (:func:`fill_depth_or_raise`)."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Protocol, runtime_checkable

import numpy as np

from pipelines.picking.errors import PickingError
from ranet.postprocess import FilteredMaps
from scenes.camera import RgbdFrame


@dataclass(frozen=True)
class GraspPose:
    """A top-down grasp in the world frame."""

    position: np.ndarray  # (3,) [m] fingertip centre (TCP) at grasp
    yaw: float  # [rad] world yaw of the closing direction, in (-pi/2, pi/2]
    width_m: float  # [m] opening to command before closing
    quality: float  # planner's score, higher is better
    image: dict = field(default_factory=dict)  # optional image-space info: u, v, angle, width_px

    def to_dict(self) -> dict:
        """The JSON form used by episode files and logs: position, yaw, width_m, quality and the image fields."""
        return {"position": [float(x) for x in self.position], "yaw": float(self.yaw), "width_m": float(self.width_m),
                "quality": float(self.quality), **{k: float(v) for k, v in self.image.items()}}



@dataclass
class PlanResult:
    """What a planner returns for one observation."""

    grasps: list[GraspPose]  # best first
    # the filtered pixel-wise maps a network planner saw: quality, angle [rad], width_px [px] (angle and width
    # computed when first read, e.g. by the episode log); None for a planner without a network
    maps: FilteredMaps | None = None
    rejected: dict[str, int] = field(default_factory=dict)  # candidates dropped by the planner, per reason
    verified: bool = False  # the grasps were checked by a look-ahead: the round does not second-guess them

    def __len__(self) -> int:
        return len(self.grasps)


@runtime_checkable
class Planner(Protocol):
    """A planner: ``name`` and ``plan(frame, world, rng)``.

    ``world`` is a :class:`~pipelines.picking.information.PlannerView` (plain numbers: table, workspace, the arm's
    joints) for a network planner, a :class:`~pipelines.picking.information.SimulatorWorld` (the Scene and the
    round's executor) for one that declares the class attribute ``privileged = True`` (a ceiling; absent means
    False, see :func:`~pipelines.picking.information.is_privileged`).
    """

    name: str

    def plan(self, frame: RgbdFrame, world, rng: np.random.Generator) -> PlanResult: ...


def fill_depth_or_raise(depth: np.ndarray) -> np.ndarray:
    """Missing depth (NaN, inf, <= 0) filled with the nearest valid pixel; no valid pixel is an error.

    (:func:`ranet.data.fill_depth` returns zeros for an image without a valid pixel instead: a planner must not
    plan on such an image.)
    """
    from ranet.data import fill_depth

    d = np.asarray(depth, dtype=np.float32)
    if not np.any(np.isfinite(d) & (d > 0)):
        raise PickingError("depth image has no valid pixel")
    return fill_depth(d)
