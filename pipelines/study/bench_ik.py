"""IK benchmark: random top-down grasp poses inside the workspace, reachability, errors and solve times."""

from __future__ import annotations

import math
import os
import time
from dataclasses import asdict, dataclass

import numpy as np

from pipelines.study.errors import StudyError
from robot import READY_Q, IKSolver

WORKSPACE_LOW = (0.35, -0.15, 0.02)
WORKSPACE_HIGH = (0.65, 0.15, 0.30)


@dataclass
class BenchIKConfig:
    n: int = 200  # number of random poses
    seed: int = 0  # seed of the numpy Generator drawing the poses
    json_out: str | None = None  # write the summary here as JSON
    table_z: float = 0.0  # table height for the IK model [m]

    def __post_init__(self):
        if self.n < 1:
            raise StudyError(f"--n must be >= 1, got {self.n}")
        if self.json_out is not None:
            parent = os.path.dirname(os.path.abspath(self.json_out))
            if not os.path.isdir(parent):
                raise StudyError(f"folder of --json {parent!r} does not exist")


def bench_ik(cfg: BenchIKConfig) -> dict:
    """Solve ``cfg.n`` random top-down poses and return the summary (errors in mm/deg, times in ms)."""
    rng = np.random.default_rng(cfg.seed)
    solver = IKSolver(table_z=cfg.table_z)
    solver.solve_top_down(np.array([0.5, 0.0, 0.1]), 0.0, READY_Q)  # warm-up (imports, caches)
    times_ms, pos_err, rot_err, iters = [], [], [], []
    failures: dict[str, int] = {}
    for _ in range(cfg.n):
        pos = rng.uniform(WORKSPACE_LOW, WORKSPACE_HIGH)
        yaw = rng.uniform(-math.pi, math.pi)
        t0 = time.perf_counter()
        result, _ = solver.solve_top_down(pos, yaw, READY_Q)
        times_ms.append((time.perf_counter() - t0) * 1e3)
        iters.append(result.iterations)
        if result.success:
            pos_err.append(result.pos_err_m * 1e3)
            rot_err.append(math.degrees(result.rot_err_rad))
        else:
            kind = result.reason.split(":")[0]
            failures[kind] = failures.get(kind, 0) + 1
    return {
        "config": asdict(cfg),
        "poses": cfg.n,
        "reachable": len(pos_err),
        "max_pos_err_mm": max(pos_err) if pos_err else None,
        "max_rot_err_deg": max(rot_err) if rot_err else None,
        "median_ms": float(np.median(times_ms)),
        "p90_ms": float(np.percentile(times_ms, 90)),
        "max_ms": float(np.max(times_ms)),
        "median_iterations": float(np.median(iters)),
        "failures": failures,
    }


def format_table(summary: dict) -> str:
    def fmt(v, spec):
        return "n/a" if v is None else format(v, spec)

    rows = [
        ("reachable", f"{summary['reachable']} / {summary['poses']}"),
        ("max position error", f"{fmt(summary['max_pos_err_mm'], '.4f')} mm"),
        ("max orientation error", f"{fmt(summary['max_rot_err_deg'], '.4f')} deg"),
        ("median solve time", f"{summary['median_ms']:.2f} ms"),
        ("p90 solve time", f"{summary['p90_ms']:.2f} ms"),
        ("max solve time", f"{summary['max_ms']:.2f} ms"),
        ("median iterations", f"{summary['median_iterations']:.0f}"),
    ]
    if summary["failures"]:
        rows.append(("failures", ", ".join(f"{k}: {v}" for k, v in summary["failures"].items())))
    width = max(len(k) for k, _ in rows)
    return "\n".join(f"{k:<{width}}  {v}" for k, v in rows)
