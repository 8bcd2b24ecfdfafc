"""What the gripper touched while a grasp was executed: the harness's record for the miss diagnosis and for
naming the object an attempt touched (read from the simulator's contacts; planners never see it)."""

from __future__ import annotations

import numpy as np

from pipelines.picking.observed_collision import GRIPPER_BODIES
from robot.model import ARM_BODIES

APPROACH = "approach"  # pre-opening, to the pre-grasp, down to the grasp: before the close
CLOSE = "close"  # closing and lifting


class GripperContacts:
    """Records, per phase, the objects (body ids, in the order first touched) and whether the table or another
    fixed part of the scene was touched by the hand or a finger (penetrating contacts only)."""

    def __init__(self, model, object_bodies):
        body_name = [model.body(b).name for b in range(model.nbody)]
        gripper = {b for b in range(model.nbody) if body_name[b] in GRIPPER_BODIES}
        arm = {b for b in range(model.nbody) if body_name[b] in ARM_BODIES}
        self._body = np.asarray(model.geom_bodyid, dtype=np.intp)
        self._gripper = np.isin(self._body, list(gripper))
        self._arm = np.isin(self._body, list(arm))
        self._objects = frozenset(int(b) for b in object_bodies)
        self.reset()

    def reset(self) -> None:
        self.phase = APPROACH
        self.objects: dict[str, list[int]] = {APPROACH: [], CLOSE: []}
        self.fixed: dict[str, bool] = {APPROACH: False, CLOSE: False}

    def record(self, data) -> None:
        """Called after every physics step."""
        if data.ncon == 0:
            return
        c = data.contact
        g1, g2 = np.asarray(c.geom1), np.asarray(c.geom2)
        a, b = self._gripper[g1], self._gripper[g2]
        sel = (a != b) & (np.asarray(c.dist) < 0)
        if not sel.any():
            return
        other = np.where(a, g2, g1)[sel]
        other = other[~self._arm[other]]
        for body in self._body[other].tolist():
            if body in self._objects:
                if body not in self.objects[self.phase]:
                    self.objects[self.phase].append(body)
            else:
                self.fixed[self.phase] = True

    def first_object(self) -> int | None:
        """The first object the gripper touched (approach, then closing and lifting), if any."""
        seen = self.objects[APPROACH] + self.objects[CLOSE]
        return seen[0] if seen else None
