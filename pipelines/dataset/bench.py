"""The cost and the faithfulness of a grasp trial: the same candidates trialled with each
:data:`~pipelines.picking.trials.TRIAL_PHYSICS`, their verdicts compared with ``exact``'s, next to the trial's
own chaos (the verdicts ``exact`` changes when every grasp is shifted by ``shift_m``, 10 µm: a physically
meaningless move). A physics whose verdicts differ from ``exact`` no more than that labels as well as it does."""

from __future__ import annotations

import time
from collections import Counter
from collections.abc import Callable
from dataclasses import asdict, dataclass

import mujoco
import numpy as np

from pipelines.dataset.errors import DatasetError
from pipelines.dataset.generate import SCENE_TYPES, DatasetConfig, parse_count_range
from ranet.provenance import provenance


@dataclass
class BenchTrialsConfig:
    scenes: int = 12
    seed: int = 7
    scene_types: str = "pile,packed,clutter"
    objects: str = "1-8"  # N or MIN-MAX per scene
    families: str = "seen"
    centres: int = 4
    angles: int = 4
    shift_m: float = 1e-5  # [m] the chaos probe's shift of every grasp (along world x)

    def __post_init__(self):
        if self.scenes < 1:
            raise DatasetError(f"--scenes must be >= 1, got {self.scenes}")
        if not self.shift_m > 0:
            raise DatasetError(f"--shift must be > 0, got {self.shift_m}")

    def dataset_config(self) -> DatasetConfig:
        try:
            lo_n, hi_n = parse_count_range(self.objects)
        except ValueError as exc:
            raise DatasetError(f"--objects: {exc}") from None
        return DatasetConfig(out="unused", seed=self.seed, objects_per_scene=hi_n, min_objects=lo_n,
                             scene_types=self.scene_types, families=self.families, centres=self.centres,
                             angles=self.angles)


def bench_trials(cfg: BenchTrialsConfig, on_scene: Callable[[int], None] | None = None) -> dict:
    """Trial every sampled candidate of ``cfg.scenes`` settled scenes under each physics (and ``exact`` with the
    shift); returns per physics the CPU time and physics steps per trial and the verdicts that differ from
    ``exact``'s."""
    from pipelines.picking.trials import (
        TRIAL_PHYSICS,
        GraspTrials,
        build_trial_scene,
        render_observation,
        sample_candidates,
    )

    dcfg = cfg.dataset_config()
    runs = {p: {"cpu_s": 0.0, "steps": 0, "verdicts": [], "reasons": Counter()}
            for p in (*TRIAL_PHYSICS, "exact+shift")}
    spec = mujoco.mjtState.mjSTATE_INTEGRATION
    for i in range(cfg.scenes):
        rng = np.random.default_rng([cfg.seed, i])
        kind, n = dcfg.layout_of(rng)
        scene = build_trial_scene(rng, n, randomize=dcfg.randomizer, scene=kind, families=dcfg.families)
        cands = sample_candidates(render_observation(scene), scene, rng, cfg.centres, cfg.angles)
        state0 = np.empty(mujoco.mj_stateSize(scene.model, spec))
        mujoco.mj_getState(scene.model, scene.data, state0, spec)
        order = list(runs.items())
        order = order[i % len(order):] + order[:i % len(order)]  # each physics first in turn: no warm-up bias
        for name, run in order:
            mujoco.mj_setState(scene.model, scene.data, state0, spec)  # every physics from the same settled state
            mujoco.mj_forward(scene.model, scene.data)
            trials = GraspTrials(scene, physics=name.split("+")[0])
            shift = np.array([cfg.shift_m, 0.0, 0.0]) if name.endswith("+shift") else np.zeros(3)
            t0 = time.process_time()
            results = [trials.trial(c.position + shift, c.yaw, c.opening_m, c.body) for c in cands]
            run["cpu_s"] += time.process_time() - t0
            run["steps"] += trials.steps
            run["verdicts"] += [r.success for r in results]
            run["reasons"].update(str(r.reason) or "held" for r in results)
        if on_scene is not None:
            on_scene(i + 1)
    ref = runs["exact"]
    n = len(ref["verdicts"])
    if n == 0:
        raise DatasetError("no candidates in these scenes; use more --scenes or objects")
    rows = {}
    for name, run in runs.items():
        flips = sum(a != b for a, b in zip(ref["verdicts"], run["verdicts"], strict=True))
        rows[name] = {"trials": n, "cpu_ms_per_trial": 1000 * run["cpu_s"] / n, "steps_per_trial": run["steps"] / n,
                      "speedup_vs_exact": ref["cpu_s"] / run["cpu_s"] if run["cpu_s"] else None,
                      "held": int(sum(run["verdicts"])), "verdicts_differing_from_exact": flips,
                      "differing_rate": flips / n, "reasons": dict(run["reasons"])}
    return {"config": asdict(cfg), "physics": rows, "provenance": provenance()}


def format_table(summary: dict) -> str:
    lines = ["| physics | CPU ms / trial | steps / trial | speed-up vs exact | held | verdicts differing from exact |",
             "|---|---|---|---|---|---|"]
    for name, r in summary["physics"].items():
        lines.append(f"| {name} | {r['cpu_ms_per_trial']:.1f} | {r['steps_per_trial']:.0f} | "
                     f"{r['speedup_vs_exact']:.2f}x | {r['held']} of {r['trials']} | "
                     f"{r['verdicts_differing_from_exact']} ({100 * r['differing_rate']:.1f} %) |")
    return "\n".join(lines)


__all__ = ["SCENE_TYPES", "BenchTrialsConfig", "bench_trials", "format_table"]
