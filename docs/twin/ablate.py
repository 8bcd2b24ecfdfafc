r"""Issue 25, round 15: which of the twin's assumptions costs its check the ranking (a partial, privileged ablation).

For each round of ``docs/twin/ceiling.py``'s rounds with a miss, before each executed grasp, the arm's check
(``ArmTrials``, 7 trials) on the true state with one thing changed: the other objects held still (their free joints
damped by 1e5, as the twin's static columns), or the target given the twin's mass; and the check on the depth image's
twin with the target's true mass. Round 15 stopped it after 35 (held-out) and 41 (seen) attempts
(``docs/twin/ablate/<set>.jsonl``, made with a draft of ``ArmTrials``: this script gives the same held shares, the
slips within micrometres): indicative only.

    python docs/twin/ablate.py seen|heldout OUT.jsonl
"""

import json
import os
import sys

os.environ.setdefault("MUJOCO_GL", "egl")
ROOT = os.path.join(os.path.dirname(os.path.abspath(__file__)), "..", "..")
sys.path.insert(0, ROOT)
sys.path.insert(0, os.path.join(ROOT, "docs", "calib"))
sys.path.insert(0, os.path.join(ROOT, "docs", "twin"))


def _set_mass(m, body: int, mass: float) -> None:
    """The body's mass, its inertia scaled with it."""
    m.body_inertia[body] *= mass / m.body_mass[body]
    m.body_mass[body] = mass


def main(name: str, out_path: str) -> None:
    import mujoco
    import numpy as np
    import torch
    from ceiling import _rows
    from collect import SEEN_HOUSEHOLD, run_traced

    from pipelines.picking.config import RoundConfig
    from pipelines.picking.planners.twin import ArmTrials, TwinConfig, build_twin, check_trials, twin_rng
    from pipelines.picking.round import Round
    from pipelines.picking.trials import render_observation
    from scenes.scene import build_scene

    torch.set_num_threads(1)
    cfg = TwinConfig(hand="arm")
    families = "held-out" if name == "heldout" else SEEN_HOUSEHOLD
    seeds = sorted({r["seed"] for r in _rows(name) if not r["success"]})

    def record(c):
        return {"held": c.held, "slip": c.slip_mm}

    with open(out_path, "a") as out:
        for seed in seeds:
            rnd = Round(RoundConfig(scene="pile", planner="ranet-dense", seed=seed, families=families,
                                    collision_check="observed", calibrator="none"))
            execute, rows = rnd.executor.execute, []

            def traced(chosen, t=None, execute=execute, rows=rows, rnd=rnd, seed=seed):
                g, s = chosen.grasp, rnd.scene

                def true_copy():
                    copy = build_scene("clutter", 0, objects=[o.spec for o in s.objects], settle_s=0.0)
                    for real, o in zip(s.objects, copy.objects, strict=True):
                        copy.data.qpos[o.qpos_adr:o.qpos_adr + 7] = s.data.qpos[real.qpos_adr:real.qpos_adr + 7]
                    copy.data.qvel[:] = 0.0
                    mujoco.mj_forward(copy.model, copy.data)
                    return copy

                frame = render_observation(true_copy())
                u, v = int(round(g.image["u"])), int(round(g.image["v"]))
                seg = frame.segmentation
                body = int(seg[v, u]) if 0 <= v < seg.shape[0] and 0 <= u < seg.shape[1] else -1
                r = {}
                if body > 0:
                    rng = np.random.default_rng(len(rows))
                    still = true_copy()
                    m = still.model
                    for o in still.objects:
                        if o.body_id != body:
                            adr = m.jnt_dofadr[m.body_jntadr[o.body_id]]
                            m.dof_damping[adr:adr + 6] = 1e5
                    r["true_mass"] = float(m.body_mass[body])
                    r["static"] = record(check_trials(ArmTrials(still), body, g, rng, cfg))
                    built = build_twin(frame, frame.depth, float(g.image["u"]), float(g.image["v"]), cfg)
                    if built is not None:
                        twin, target = built
                        r["twin_mass"] = float(twin.model.body_mass[target])
                        light = true_copy()
                        _set_mass(light.model, body, r["twin_mass"])
                        r["twinmass"] = record(check_trials(ArmTrials(light), body, g,
                                                            np.random.default_rng(len(rows)), cfg))
                        _set_mass(twin.model, target, r["true_mass"])
                        r["obs_truemass"] = record(check_trials(ArmTrials(twin), target, g, twin_rng(frame.depth),
                                                                cfg))
                res = execute(chosen, t)
                rows.append({"seed": seed, "attempt": len(rows), **r, "success": not res.reason,
                             "diagnosis": res.diagnosis})
                return res

            run_traced(rnd, traced)
            for r in rows:
                out.write(json.dumps(r) + "\n")
            out.flush()
            print(seed, len(rows), flush=True)


if __name__ == "__main__":
    if len(sys.argv) != 3 or sys.argv[1] not in ("seen", "heldout"):
        sys.exit("usage: python docs/twin/ablate.py seen|heldout OUT.jsonl")
    main(sys.argv[1], sys.argv[2])
