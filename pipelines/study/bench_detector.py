"""Detector benchmark: latency (fp32 and bf16 channels-last, side by side), parameters and FLOPs at 224²."""

from __future__ import annotations

import os
import platform
from dataclasses import dataclass

import numpy as np
import torch

from pipelines.common.files import ensure_writable_dir, write_json_atomic
from pipelines.common.timing import median_ms
from pipelines.study.errors import StudyError
from ranet import INPUT_SIZE
from ranet.detector import GraspDetector
from ranet.model import RanetConfig, build_model, count_flops, count_parameters
from ranet.postprocess import detect_grasps
from ranet.provenance import provenance


@dataclass
class BenchConfig:
    runs: int = 50  # timed runs per precision (after warm-up)
    warmup: int = 10
    size: int = INPUT_SIZE  # [px] network input side
    base_width: int = 24
    threads: int | None = None  # torch threads (default: all cores)
    json: str | None = None
    ablations: bool = True  # also params / FLOPs of the 8 hc/mac/ca combinations

    def __post_init__(self) -> None:
        if self.runs < 1 or self.warmup < 0:
            raise StudyError(f"--runs must be >= 1 and --warmup >= 0, got {self.runs}, {self.warmup}")


def bench(cfg: BenchConfig) -> dict:
    if cfg.threads:
        torch.set_num_threads(cfg.threads)
    torch.manual_seed(0)
    rows = {}
    for name, mc in [("ranet_rgbd", RanetConfig(base_width=cfg.base_width)),
                     ("ggcnn2_rgbd", RanetConfig(base_width=cfg.base_width, arch="ggcnn2")),
                     ("grconvnet_rgbd", RanetConfig(base_width=cfg.base_width, arch="grconvnet"))]:
        model = build_model(mc).eval()
        x = torch.randn(1, mc.in_channels, cfg.size, cfg.size, generator=torch.Generator().manual_seed(1))
        row = {"config": mc.to_dict(), "params": count_parameters(model),
               "gflop": count_flops(model, cfg.size) / 1e9}
        best = {}
        for precision in ("fp32", "bf16"):
            det = GraspDetector(model, precision=precision)
            timed = median_ms(lambda d=det, t=x: d.forward(t), cfg.runs, cfg.warmup)
            row[f"{precision}_ms"], row[f"{precision}_p90_ms"] = timed
            m = det.forward(x)[0].numpy()
            g = detect_grasps(m[0], m[1], m[2], m[3], det.postprocess, max_grasps=1, )
            best[precision] = g[0] if g else None
        a, b = best["fp32"], best["bf16"]
        row["best_grasp_identical"] = bool(a is not None and b is not None and a.center == b.center
                                           and abs(a.angle - b.angle) < np.radians(1))
        row["best_grasp_fp32"] = None if a is None else [a.center[0], a.center[1], a.angle]
        row["best_grasp_bf16"] = None if b is None else [b.center[0], b.center[1], b.angle]
        rows[name] = row
    ablations = []
    if cfg.ablations:
        for hc in (True, False):
            for mac in (True, False):
                for ca in (True, False):
                    mc = RanetConfig(base_width=cfg.base_width, hc=hc, mac=mac, ca=ca)
                    model = build_model(mc)
                    ablations.append({"hc": hc, "mac": mac, "ca": ca, "params": count_parameters(model),
                                      "gflop": round(count_flops(model, cfg.size) / 1e9, 3)})
    result = {"machine": {"cpu": platform.processor() or platform.machine(), "cores": os.cpu_count(),
                          "torch_threads": torch.get_num_threads(), "torch": torch.__version__},
              "size": cfg.size, "batch": 1, "runs": cfg.runs, "models": rows, "ablations": ablations,
              "ranet_fp32_ms": rows["ranet_rgbd"]["fp32_ms"], "ranet_bf16_ms": rows["ranet_rgbd"]["bf16_ms"],
              "ggcnn2_bf16_ms": rows["ggcnn2_rgbd"]["bf16_ms"],
              "grconvnet_bf16_ms": rows["grconvnet_rgbd"]["bf16_ms"],
              "ranet_gflop": rows["ranet_rgbd"]["gflop"], "provenance": provenance()}
    if cfg.json:
        ensure_writable_dir(os.path.dirname(os.path.abspath(cfg.json)))
        write_json_atomic(cfg.json, result)
    return result


def format_rows(result: dict) -> str:
    """One line per model: parameters, FLOPs, fp32 and bf16 latency, whether the best grasps agree."""
    return "\n".join(
        f"{name:15s} params {row['params']:>9,d}  {row['gflop']:6.2f} GFLOP  "
        f"fp32 {row['fp32_ms']:6.1f} ms  bf16 {row['bf16_ms']:6.1f} ms  "
        f"best grasp identical: {row['best_grasp_identical']}" for name, row in result["models"].items())
