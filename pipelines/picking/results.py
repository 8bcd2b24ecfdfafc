"""What a round returns: its attempts (:class:`Attempt`), the round (:class:`RoundResult`) and an observation
without an executable grasp (:class:`NoGrasp`), with their JSON forms (``episodes.jsonl``, the logs' /events)."""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field

from pipelines.picking.planners import GraspPose
from pipelines.picking.protocol import Failure


@dataclass
class Attempt:
    index: int
    success: bool
    reason: Failure | str  # '' on success, else a Failure
    object: str | None = None  # body name of the object the attempt is counted for (see ``attribution``)
    shape: str | None = None
    grasp: GraspPose | None = None  # the grasp executed (with the opening actually commanded)
    candidates_tried: int = 0
    diagnosis: str = ""  # a failed grasp's cause (pipelines.picking.execute.MISS_CAUSES), from the simulator
    # how ``object`` was found (harness-side, from the simulator): "held" (between the pads after the lift),
    # "touched" (the first object the hand or a finger touched), "nearest" (nearest (x, y) to the grasp centre)
    attribution: str = ""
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
            f"{f' ({self.attribution})' if self.attribution not in ('', 'held') else ''}"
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
    depth_noise: str = "none"  # the sensor noise the planner saw (scenes.noise)
    ended: list[dict] = field(default_factory=list)  # --place bin: where each object ended (object, shape, xyz, where)
    collision_check: str = ""  # the check the candidates passed: observed (the depth image) or simulator
    ceiling: bool = False  # a privileged planner (it read the simulator): its figures are ceilings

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
        in_bin = f", {sum(e['where'] == 'bin' for e in self.ended)} in the bin" if self.ended else ""
        return (
            f"round seed={self.seed}: {self.successes}/{n} grasps succeeded ({100 * rate:.0f}%),"
            f" {self.removed}/{self.objects} objects cleared{in_bin}, stop: {self.stop_reason},"
            f" wall {self.wall_s:.1f}s, sim {self.sim_s:.1f}s"
        )


NO_WORTH_PREFIX = "no grasp worth trying"  # a round's stop_reason when the calibrated stop rule ended it


@dataclass(frozen=True)
class NoGrasp:
    """An observation that gave no executable grasp: the round stops."""

    planned: int  # grasps the planner returned
    rejected: dict[str, int]  # why each was dropped (planner's and feasibility checks' reasons)
    below: tuple[float, float] | None = None  # (quality, stop_below): the best executable grasp was not worth it

    def reason(self) -> str:
        if self.below is not None:
            return f"{NO_WORTH_PREFIX} (best executable quality {self.below[0]:.3f} < {self.below[1]:.3f})"
        if not self.planned:
            why = ", ".join(f"{n} {k}" for k, n in sorted(self.rejected.items()))
            return f"no grasp left ({why})" if why else "no grasp left"
        return f"no feasible grasp ({self.planned} candidates: " + ", ".join(
            f"{n} {k}" for k, n in sorted(self.rejected.items())) + ")"
