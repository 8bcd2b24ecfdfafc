"""The benchmark suite: the grasp stack's speed on this machine, side by side, against the CPU's physical limit.

Includes every installed inference runtime (:mod:`ranet.runtimes`): latency side by side and best-grasp
agreement with torch fp32 (:mod:`pipelines.study.runtimes`)."""

from __future__ import annotations

import os
import tempfile
import time
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from pipelines.common.files import ensure_writable_dir, write_json_atomic
from pipelines.study.errors import StudyError

GOALS = {"ranet_bf16_ms": ("<=", 17.0), "eval_speedup_2_workers": (">=", 1.8), "clutter_round_s": ("<=", 10.0),
         "best_grasp_agreement": (">=", 0.99)}


@dataclass
class BenchSuiteConfig:
    json: str | None = None  # write the figures here
    quick: bool = False  # fewer runs and scenes (a smoke run, not the reported figures)
    checkpoint: str | None = None  # RANET checkpoint for the agreement test (default: the shipped one)

    def __post_init__(self):
        if self.json is not None:
            ensure_writable_dir(os.path.dirname(os.path.abspath(self.json)))


def matmul_peak_gflops(n: int = 2048, seconds: float = 2.0) -> float:
    """Measured bf16 matmul throughput [GFLOP/s] of this CPU with torch's threads (AMX where present)."""
    import torch

    g = torch.Generator().manual_seed(0)
    a = torch.randn(n, n, generator=g).to(torch.bfloat16)
    b = torch.randn(n, n, generator=g).to(torch.bfloat16)
    for _ in range(3):
        torch.matmul(a, b)
    best = 0.0
    t_end = time.perf_counter() + seconds
    while time.perf_counter() < t_end:
        t0 = time.perf_counter()
        torch.matmul(a, b)
        best = max(best, 2 * n**3 / (time.perf_counter() - t0) / 1e9)
    return best


def grasp_agreement(n_scenes: int, checkpoint=None, seed: int = 900000) -> dict:
    """Fraction of rendered scenes where bf16's best grasp is within 2 px and 10 deg of fp32's."""
    from pipelines.study.runtimes import runtime_agreement

    return _bf16_row(runtime_agreement(n_scenes, checkpoint, ["torch_bf16"], seed))


def _bf16_row(agreement: dict) -> dict:
    row = agreement["runtimes"]["torch_bf16"]
    return {"scenes": agreement["scenes"], "agreement": row["agreement"], "worst_px": row["worst_px"],
            "worst_deg": row["worst_deg"]}


def trajectory_planning_ms(n: int, seed: int = 0) -> dict:
    from robot.model import JOINT_LOWER, JOINT_UPPER
    from robot.trajectory import plan_joint_trajectory

    rng = np.random.default_rng(seed)
    lo, hi = JOINT_LOWER + 0.1, JOINT_UPPER - 0.1
    ts = []
    for _ in range(n):
        q0, q1 = rng.uniform(lo, hi), rng.uniform(lo, hi)
        t0 = time.perf_counter()
        plan_joint_trajectory(q0, q1, speed_fraction=0.6)
        ts.append((time.perf_counter() - t0) * 1e3)
    return {"median_ms": float(np.median(ts)), "p90_ms": float(np.percentile(ts, 90))}


def sim_steps_per_s(steps: int) -> float:
    import mujoco

    from scenes.scene import build_scene

    scene = build_scene("clutter", rng=0)
    t0 = time.perf_counter()
    for _ in range(steps):
        mujoco.mj_step(scene.model, scene.data)
    return steps / (time.perf_counter() - t0)


def eval_speedup(rounds: int, planner: str, checkpoint=None) -> dict:
    """Wall time of the batch evaluator (process start-up included) with 1 and 2 workers."""
    from pipelines.batch import EvaluateConfig, evaluate
    from pipelines.picking import RoundConfig

    out = {}
    with tempfile.TemporaryDirectory() as tmp:
        for workers in (1, 2):
            cfg = EvaluateConfig(out=os.path.join(tmp, f"w{workers}"), rounds=rounds, workers=workers,
                                 round=RoundConfig(scene="clutter", planner=planner, seed=800000,
                                                   checkpoint=checkpoint))
            t0 = time.perf_counter()
            evaluate(cfg)
            out[f"wall_s_{workers}_workers"] = time.perf_counter() - t0
    out["speedup"] = out["wall_s_1_workers"] / out["wall_s_2_workers"]
    return out


def bench_suite(cfg: BenchSuiteConfig, log: Callable[[str], None] | None = None) -> dict:
    """Every figure of the suite; ``log(line)`` receives progress lines as they are measured."""
    log = log or (lambda _line: None)
    import torch

    from pipelines.picking import RoundConfig, run_round
    from pipelines.study.bench_detector import BenchConfig, bench
    from pipelines.study.bench_ik import BenchIKConfig, bench_ik
    from pipelines.study.runtimes import format_agreement, format_latency, runtime_agreement, runtime_latency
    from ranet.checkpoint import DEFAULT_CHECKPOINT
    from ranet.runtimes import available_runtimes

    ckpt = cfg.checkpoint or (DEFAULT_CHECKPOINT if os.path.isfile(DEFAULT_CHECKPOINT) else None)
    if ckpt is None:
        raise StudyError(f"no RANET checkpoint: {DEFAULT_CHECKPOINT!r} is missing; pass --checkpoint")
    planner = "ranet"
    q = cfg.quick
    res: dict = {"quick": q, "machine": {"cores": os.cpu_count(), "torch_threads": torch.get_num_threads(),
                                         "torch": torch.__version__}}
    det = bench(BenchConfig(runs=20 if q else 60, warmup=5 if q else 10, ablations=False))
    res["models"] = det["models"]
    for k in ("ranet_fp32_ms", "ranet_bf16_ms", "grconvnet_bf16_ms", "ggcnn2_bf16_ms", "ranet_gflop"):
        res[k] = det[k]
    res["ranet_bf16_p90_ms"] = det["models"]["ranet_rgbd"]["bf16_p90_ms"]
    res["ranet_fp32_p90_ms"] = det["models"]["ranet_rgbd"]["fp32_p90_ms"]
    res["peak_gflops"] = matmul_peak_gflops(seconds=1.0 if q else 3.0)
    res["ranet_bf16_gflops"] = res["ranet_gflop"] / (res["ranet_bf16_ms"] / 1e3)
    res["fraction_of_peak"] = res["ranet_bf16_gflops"] / res["peak_gflops"]
    log(f"bf16 matmul peak {res['peak_gflops']:.0f} GFLOP/s; RANET bf16 reaches {res['ranet_bf16_gflops']:.0f} "
          f"GFLOP/s = {100 * res['fraction_of_peak']:.1f} % of it")
    runtimes = available_runtimes()
    ra = runtime_agreement(20 if q else 100, ckpt, [n for n in runtimes if n != "torch_fp32"])
    res["runtime_agreement"] = ra
    ag = res["agreement"] = _bf16_row(ra)
    res["best_grasp_agreement"] = ag["agreement"]
    log(f"bf16 vs fp32 best grasp: {100 * ag['agreement']:.1f} % of {ag['scenes']} scenes within 2 px / 10 deg")
    log(format_agreement(ra))
    rl = runtime_latency(ckpt, runtimes, runs=20 if q else 60, warmup=5 if q else 10)
    res["runtime_latency"] = rl
    log(format_latency(rl))
    ik = bench_ik(BenchIKConfig(n=50 if q else 200))
    res["ik"] = {k: ik[k] for k in ("reachable", "poses", "median_ms", "p90_ms", "max_pos_err_mm")}
    res["ik_median_ms"] = ik["median_ms"]
    res["trajectory"] = trajectory_planning_ms(50 if q else 200)
    res["trajectory_median_ms"] = res["trajectory"]["median_ms"]
    res["sim_steps_per_s"] = sim_steps_per_s(1000 if q else 5000)
    t0 = time.perf_counter()
    rr = run_round(RoundConfig(scene="clutter", planner=planner, seed=700000, checkpoint=ckpt))
    res["clutter_round_s"] = time.perf_counter() - t0
    res["clutter_round"] = {"attempts": len(rr.attempts), "successes": rr.successes, "sim_s": rr.sim_s}
    sp = eval_speedup(4 if q else 20, planner, ckpt)
    res["eval"] = sp
    res["eval_speedup_2_workers"] = sp["speedup"]
    res["goals"] = {k: {"goal": f"{op} {v}", "met": (res[k] <= v) if op == "<=" else (res[k] >= v)}
                    for k, (op, v) in GOALS.items()}
    if cfg.json:
        write_json_atomic(cfg.json, res)
    return res


def format_table(r: dict) -> str:
    rows = [
        ("RANET-RGBD fp32 median / p90", f"{r['ranet_fp32_ms']:.1f} / {r['ranet_fp32_p90_ms']:.1f} ms"),
        ("RANET-RGBD bf16 median / p90", f"{r['ranet_bf16_ms']:.1f} / {r['ranet_bf16_p90_ms']:.1f} ms"),
        ("GR-ConvNet-like bf16", f"{r['grconvnet_bf16_ms']:.1f} ms"),
        ("GG-CNN2-like bf16", f"{r['ggcnn2_bf16_ms']:.1f} ms"),
        ("bf16 best grasp = fp32's", f"{100 * r['best_grasp_agreement']:.1f} %"),
        ("RANET GFLOP / pass", f"{r['ranet_gflop']:.2f}"),
        ("bf16 matmul peak", f"{r['peak_gflops']:.0f} GFLOP/s"),
        ("RANET share of peak", f"{100 * r['fraction_of_peak']:.1f} %"),
        ("IK median", f"{r['ik_median_ms']:.2f} ms"),
        ("trajectory planning median", f"{r['trajectory_median_ms']:.3f} ms"),
        ("simulation", f"{r['sim_steps_per_s']:.0f} steps/s"),
        ("clutter round wall", f"{r['clutter_round_s']:.2f} s"),
        ("evaluator speed-up, 2 workers", f"{r['eval_speedup_2_workers']:.2f}x"),
    ]
    agree = r.get("runtime_agreement", {}).get("runtimes", {})
    for name, row in r.get("runtime_latency", {}).get("runtimes", {}).items():
        share = f", best grasp = fp32's {100 * agree[name]['agreement']:.1f} %" if name in agree else ""
        rows.append((f"runtime {name} median / p90", f"{row['median_ms']:.1f} / {row['p90_ms']:.1f} ms{share}"))
    w = max(len(a) for a, _ in rows)
    lines = [f"{a:<{w}}  {b}" for a, b in rows]
    for k, g in r["goals"].items():
        lines.append(f"goal {k} {g['goal']}: {'met' if g['met'] else 'NOT met'}")
    return "\n".join(lines)
