"""A planner for the evaluator's fault tests: the oracle, except on the seeds listed in ``RANET_TEST_FAULTS``,
where it raises (``crash``) or SIGKILLs its own worker process (``kill``) when asked for its first grasps.

``RANET_TEST_FAULTS`` is a comma-separated list of ``KIND:SEED[:TRIES]``: without TRIES the fault fires on
every try of that seed, with it only on the first TRIES tries (counted by files in ``RANET_TEST_FAULT_DIR``).
A ``kill`` in the evaluator's own process (one local worker) raises instead, so that the test survives.
Used as ``RoundConfig(planner="tests.pipelines.batch.faulty_planner:make")``.
"""

from __future__ import annotations

import multiprocessing as mp
import os
import signal

from pipelines.picking import OraclePlanner

FAULT_ENV = "RANET_TEST_FAULTS"
KILL_ENV = "RANET_TEST_KILL_ANY_PROCESS"  # "1": kill even without a multiprocessing parent (Ray workers)
MARKS_ENV = "RANET_TEST_FAULT_DIR"
PLANNER = "tests.pipelines.batch.faulty_planner:make"


def make(round_cfg):
    return FaultyPlanner(None if round_cfg is None else round_cfg.seed)


def _faults(seed: int) -> list[tuple[str, int | None]]:
    out = []
    for part in os.environ.get(FAULT_ENV, "").split(","):
        fields = part.strip().split(":")
        if len(fields) in (2, 3) and fields[0] in ("crash", "kill") and int(fields[1]) == seed:
            out.append((fields[0], int(fields[2]) if len(fields) == 3 else None))
    return out


class FaultyPlanner(OraclePlanner):
    name = "faulty"

    def __init__(self, seed: int | None):
        super().__init__()
        self.seed = seed
        self.fired = False

    def plan(self, frame, scene, rng):
        if not self.fired and self.seed is not None:
            self.fired = True
            for kind, tries in _faults(self.seed):
                marks = os.environ[MARKS_ENV]
                done = sum(name.startswith(f"{self.seed}_") for name in os.listdir(marks))
                if tries is not None and done >= tries:
                    continue
                open(os.path.join(marks, f"{self.seed}_{done}"), "w").close()
                if kind == "kill" and (mp.parent_process() is not None or os.environ.get(KILL_ENV) == "1"):
                    os.kill(os.getpid(), signal.SIGKILL)
                raise RuntimeError(f"injected {kind} fault in round seed={self.seed}")
        return super().plan(frame, scene, rng)
