"""The benchmark suite: the grasp stack's speed on this machine, side by side, against the CPU's physical limit.

Includes every installed inference runtime (:mod:`ranet.runtimes`): latency side by side and best-grasp
agreement with torch fp32 (:mod:`pipelines.study.runtimes`)."""

from __future__ import annotations

import importlib.util
import os
import tempfile
import time
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from pipelines.common.files import ensure_writable_dir, read_json, write_json_atomic
from pipelines.study.errors import StudyError
from ranet.provenance import provenance

GOALS = {"ranet_bf16_ms": ("<=", 17.0), "clutter_round_s": ("<=", 10.0), "ranet_best_ms": ("<=", 4.0),
         "frame_to_grasps_ms": ("<=", 8.0), "best_grasp_agreement": (">=", 0.99),
         "eval_speedup_2_workers": (">=", 1.9), "ray_speedup_2_workers": (">=", 1.8),
         "default_runtime_ratio": ("<=", 1.1)}
KIND_ROWS = (("default runtime", lambda r: f"{r['default_runtime']['name']} ({r['default_runtime']['precision']})"),
             ("default runtime, network", lambda r: f"{r['default_runtime']['median_ms']:.1f} ms"),
             ("fastest runtime, network", lambda r: f"{r['ranet_best_runtime']} {r['ranet_best_ms']:.1f} ms"),
             ("default / fastest", lambda r: f"{r['default_runtime_ratio']:.2f}x"),
             ("frame to world grasps",
              lambda r: f"{r['frame_to_grasps_ms']:.1f} ms ({r['frame_to_grasps']['runtime']})"),
             ("clutter round wall", lambda r: f"{r['clutter_round_s']:.2f} s"))
"""The figures :func:`format_kinds` tabulates for every CPU kind docs/bench.json has seen."""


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


def _bf16_row(agreement: dict) -> dict:
    """bf16's row of :func:`~pipelines.study.runtimes.runtime_agreement`: the fraction of rendered scenes where its
    best grasp is within 2 px and 10 deg of fp32's, and the worst offsets."""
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


def frame_to_grasps_ms(n_frames: int, checkpoint=None, runtime: str | None = None, runs: int = 3) -> dict:
    """RGB-D frame in, world grasps out: the closed loop's RANET planner (fill, normalise, resize, network,
    filters, peaks, refinement, fall-back candidates, deprojection) on rendered frames; median over frames of the
    best of ``runs`` calls, and the network's share of it."""
    from pipelines.picking.planners import RanetPlanner
    from pipelines.study.runtimes import render_frames
    from ranet.runtimes import default_runtime

    name = runtime or default_runtime()
    planner = RanetPlanner(checkpoint, runtime=name)
    rng = np.random.default_rng(0)
    totals, nets = [], []
    for frame in render_frames(n_frames, seed=910000):
        x, _ = planner.detector.input_tensor(frame.rgb, frame.depth)
        planner.plan(frame, None, rng)  # warm
        best_total = best_net = float("inf")
        for _ in range(runs):
            t0 = time.perf_counter()
            planner.plan(frame, None, rng)
            t1 = time.perf_counter()
            planner.detector.runtime(x)
            t2 = time.perf_counter()
            best_total, best_net = min(best_total, (t1 - t0) * 1e3), min(best_net, (t2 - t1) * 1e3)
        totals.append(best_total)
        nets.append(best_net)
    return {"runtime": name, "frames": n_frames, "median_ms": float(np.median(totals)),
            "p90_ms": float(np.percentile(totals, 90)), "network_median_ms": float(np.median(nets))}


def eval_speedup(rounds: int, planner: str, checkpoint=None, backend: str = "local") -> dict:
    """Wall time of the batch evaluator with 1 and 2 workers: start-up included (``speedup``) and in steady
    state (``steady_speedup``: rounds per second after every worker's first round, so imports, model loading and
    the first inference are left out)."""
    from pipelines.batch import EvaluateConfig, evaluate
    from pipelines.picking import RoundConfig

    out = {"rounds": rounds, "backend": backend}
    with tempfile.TemporaryDirectory() as tmp:
        for workers in (1, 2):
            cfg = EvaluateConfig(out=os.path.join(tmp, f"w{workers}"), rounds=rounds, workers=workers,
                                 backend=backend, round=RoundConfig(scene="clutter", planner=planner, seed=800000,
                                                                    checkpoint=checkpoint))
            done: list[float] = []
            t0 = time.perf_counter()
            evaluate(cfg, on_round=lambda _ep, _all, d=done: d.append(time.perf_counter()))
            out[f"wall_s_{workers}_workers"] = time.perf_counter() - t0
            if len(done) > workers:
                out[f"steady_rounds_per_s_{workers}_workers"] = (len(done) - workers) / (done[-1] - done[workers - 1])
    out["speedup"] = out["wall_s_1_workers"] / out["wall_s_2_workers"]
    if "steady_rounds_per_s_2_workers" in out and "steady_rounds_per_s_1_workers" in out:
        out["steady_speedup"] = out["steady_rounds_per_s_2_workers"] / out["steady_rounds_per_s_1_workers"]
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
    from ranet.runtimes import available_runtimes, choose_runtime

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
    res["best_grasp_agreement"] = min(r["agreement"] for r in ra["runtimes"].values())
    res["best_grasp_agreement_by_runtime"] = {n: r["agreement"] for n, r in ra["runtimes"].items()}
    log(f"bf16 vs fp32 best grasp: {100 * ag['agreement']:.1f} % of {ag['scenes']} scenes within 2 px / 10 deg")
    log(format_agreement(ra))
    rl = runtime_latency(ckpt, runtimes, runs=20 if q else 60, warmup=5 if q else 10)
    res["runtime_latency"] = rl
    res["ranet_ms"] = {n: r["median_ms"] for n, r in rl["runtimes"].items()}
    res["ranet_best_runtime"] = min(res["ranet_ms"], key=res["ranet_ms"].get)
    res["ranet_best_ms"] = res["ranet_ms"][res["ranet_best_runtime"]]
    log(format_latency(rl))
    choice = choose_runtime()
    res["default_runtime"] = {"name": choice.name, "precision": choice.precision, "why": choice.why,
                              "median_ms": res["ranet_ms"][choice.name]}
    res["default_runtime_ratio"] = res["ranet_ms"][choice.name] / res["ranet_best_ms"]
    log(f"{choice.line()}: {res['ranet_ms'][choice.name]:.1f} ms, {res['default_runtime_ratio']:.2f}x the fastest "
        f"({res['ranet_best_runtime']})")
    ftg = res["frame_to_grasps"] = frame_to_grasps_ms(10 if q else 40, ckpt)
    res["frame_to_grasps_ms"] = ftg["median_ms"]
    log(f"frame to world grasps ({ftg['runtime']}): median {ftg['median_ms']:.1f} ms, of which the network "
        f"{ftg['network_median_ms']:.1f} ms")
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
    sp = eval_speedup(4 if q else 200, planner, ckpt)
    res["eval"] = sp
    res["eval_speedup_2_workers"] = sp.get("steady_speedup", sp["speedup"])
    res["eval_speedup_2_workers_with_startup"] = sp["speedup"]
    log(f"evaluator, 2 workers over 1: {sp['speedup']:.2f}x with start-up, {res['eval_speedup_2_workers']:.2f}x "
        "steady state")
    if importlib.util.find_spec("ray") is not None:
        rs = res["ray_eval"] = eval_speedup(4 if q else 100, planner, ckpt, backend="ray")
        res["ray_speedup_2_workers"] = rs.get("steady_speedup", rs["speedup"])
        res["ray_speedup_2_workers_with_startup"] = rs["speedup"]
    else:
        res["ray_speedup_2_workers"] = float("nan")
        log("ray is not installed (pip install -e '.[cluster]'): ray_speedup_2_workers not measured")
    res["goals"] = {k: {"goal": f"{op} {v}", "met": bool((res[k] <= v) if op == "<=" else (res[k] >= v))}
                    for k, (op, v) in GOALS.items()}
    res["provenance"] = provenance(choice.name, choice.precision)
    res["cpu_kind"] = res["provenance"]["cpu"]["kind"]
    if cfg.json:
        res["by_cpu_kind"] = by_cpu_kind(read_json(cfg.json), res)
        write_json_atomic(cfg.json, res)
    return res


def by_cpu_kind(previous: dict | None, res: dict) -> dict:
    """Every CPU kind's last full run: those of ``previous`` (the file being replaced) and this one.

    A file written before runs recorded provenance is filed under ``amx``: every earlier run of the suite was on
    the AMX machine (its OpenVINO bf16 figures prove native bf16)."""
    kinds = dict((previous or {}).get("by_cpu_kind") or {})
    if previous and not previous.get("by_cpu_kind") and "ranet_ms" in previous:
        old = dict(previous)
        if "default_runtime" not in old and "openvino_bf16" in old["ranet_ms"]:  # today's rule on native bf16
            ms = old["ranet_ms"]["openvino_bf16"]
            old["default_runtime"] = {"name": "openvino_bf16", "precision": "bf16", "median_ms": ms,
                                      "why": "today's rule on native bf16, applied to this run's figures"}
            old["default_runtime_ratio"] = ms / old["ranet_best_ms"]
        kinds[(old.get("provenance") or {}).get("cpu", {}).get("kind", "amx")] = old
    if not res.get("quick"):
        kinds[res["cpu_kind"]] = {k: v for k, v in res.items() if k != "by_cpu_kind"}
    return kinds


def format_kinds(kinds: dict) -> str:
    """A table of :data:`KIND_ROWS`, a column per CPU kind."""
    names = sorted(kinds)
    cells = [[label] + [_cell(get, kinds[k]) for k in names] for label, get in KIND_ROWS]
    head = ["CPU kind"] + names
    w = [max(len(r[i]) for r in [head, *cells]) for i in range(len(head))]
    return "\n".join("  ".join(c.ljust(w[i]) for i, c in enumerate(r)) for r in [head, *cells])


def _cell(get, r: dict) -> str:
    try:
        return get(r)
    except (KeyError, TypeError):
        return "not measured"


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
        ("evaluator speed-up, 2 workers (steady / with start-up)",
         f"{r['eval_speedup_2_workers']:.2f}x / {r['eval_speedup_2_workers_with_startup']:.2f}x"),
        ("Ray evaluator speed-up, 2 workers", f"{r['ray_speedup_2_workers']:.2f}x"),
        ("fastest runtime", f"{r['ranet_best_runtime']} {r['ranet_best_ms']:.1f} ms"),
        ("default runtime", f"{r['default_runtime']['name']} {r['default_runtime']['median_ms']:.1f} ms "
                            f"({r['default_runtime_ratio']:.2f}x the fastest): {r['default_runtime']['why']}"),
        ("frame to world grasps", f"{r['frame_to_grasps_ms']:.1f} ms ({r['frame_to_grasps']['runtime']})"),
        ("lowest best-grasp agreement over runtimes", f"{100 * r['best_grasp_agreement']:.1f} %"),
    ]
    agree = r.get("runtime_agreement", {}).get("runtimes", {})
    for name, row in r.get("runtime_latency", {}).get("runtimes", {}).items():
        share = f", best grasp = fp32's {100 * agree[name]['agreement']:.1f} %" if name in agree else ""
        rows.append((f"runtime {name} median / p90", f"{row['median_ms']:.1f} / {row['p90_ms']:.1f} ms{share}"))
    w = max(len(a) for a, _ in rows)
    lines = [f"{a:<{w}}  {b}" for a, b in rows]
    for k, g in r["goals"].items():
        lines.append(f"goal {k} {g['goal']}: {'met' if g['met'] else 'NOT met'}")
    if r.get("by_cpu_kind"):
        lines += ["", "every CPU kind seen (docs/bench.json):", format_kinds(r["by_cpu_kind"])]
    return "\n".join(lines)
