r"""Issue 25, round 15: which of the twin's assumptions costs its check the ranking (a partial, privileged ablation).

For each round of ``docs/twin/ceiling.py``'s rounds with a miss, before each executed grasp, the arm's check
(``ArmTrials``, 7 trials) on the true state with one thing changed: the other objects held still (their free joints
damped by 1e5, as the twin's static columns), or the target given the twin's mass; and the check on the depth image's
twin with the target's true mass. Round 15 stopped it after 35 (held-out) and 41 (seen) attempts
(``docs/twin/ablate/<set>.jsonl``, made with a draft of ``ArmTrials``: this script gave the same held shares, the
slips within micrometres): indicative only. Round 20: the masses are now set with ``set_body_mass``, which recomputes
the model's constants; round 15's rows were made without that, and a body made much lighter (``obs_truemass``) can
blow up so.

    python docs/twin/ablate.py seen|heldout OUT.jsonl
"""

import os
import sys

os.environ.setdefault("MUJOCO_GL", "egl")
ROOT = os.path.join(os.path.dirname(os.path.abspath(__file__)), "..", "..")
sys.path.insert(0, ROOT)
sys.path.insert(0, os.path.join(ROOT, "docs", "calib"))
sys.path.insert(0, os.path.join(ROOT, "docs", "twin"))


def main(name: str, out_path: str) -> None:
    import numpy as np
    from ceiling import each_attempt, under_grasp

    from pipelines.picking.planners.twin import (
        ArmTrials,
        TwinConfig,
        build_twin,
        check_trials,
        set_body_mass,
        twin_rng,
    )
    from pipelines.picking.trials import copy_scene, render_observation

    cfg = TwinConfig(hand="arm")

    def record(c):
        return {"held": c.held, "slip": c.slip_mm}

    def check(rnd, g, index):
        frame = render_observation(copy_scene(rnd.scene, True))
        body = under_grasp(frame, g)
        if body <= 0:
            return {}
        still = copy_scene(rnd.scene, True)
        m = still.model
        for o in still.objects:
            if o.body_id != body:
                adr = m.jnt_dofadr[m.body_jntadr[o.body_id]]
                m.dof_damping[adr:adr + 6] = 1e5
        r = {"true_mass": float(m.body_mass[body])}
        r["static"] = record(check_trials(ArmTrials(still), body, g, np.random.default_rng(index), cfg))
        built = build_twin(frame, frame.depth, float(g.image["u"]), float(g.image["v"]), cfg)
        if built is not None:
            twin, target = built
            r["twin_mass"] = float(twin.model.body_mass[target])
            light = copy_scene(rnd.scene, True)
            set_body_mass(light, body, r["twin_mass"])
            r["twinmass"] = record(check_trials(ArmTrials(light), body, g, np.random.default_rng(index), cfg))
            set_body_mass(twin, target, r["true_mass"])
            r["obs_truemass"] = record(check_trials(ArmTrials(twin), target, g, twin_rng(frame.depth), cfg))
        return r

    each_attempt(name, out_path, check)


if __name__ == "__main__":
    if len(sys.argv) != 3 or sys.argv[1] not in ("seen", "heldout"):
        sys.exit("usage: python docs/twin/ablate.py seen|heldout OUT.jsonl")
    main(sys.argv[1], sys.argv[2])
