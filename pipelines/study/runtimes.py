"""The inference runtimes compared with torch fp32: best-grasp agreement on rendered scenes and latency.

:func:`runtime_agreement`: for each runtime, the share of rendered scenes whose best grasp is within 2 px and
10° of torch fp32's (plus the largest map difference). :func:`runtime_latency`: median / p90 latency of one
forward pass per runtime, all measured side by side in one process with the same threads and input.
:func:`verify_onnx`: an exported ONNX file against torch fp32 on rendered frames (``python -m pipelines.export``).
"""

from __future__ import annotations

import math
import time
from collections.abc import Iterator, Sequence
from dataclasses import dataclass

import numpy as np
import torch

from pipelines.study.errors import StudyError

AGREE_PX = 2.0  # best grasps agree when their centres are at most this far apart [px, original image]
AGREE_DEG = 10.0  # ... and their angles differ by at most this [deg]
IDENTICAL_DEG = 1.0  # "identical": the same peak pixel and angles within this [deg]
REFERENCE = "torch_fp32"
SCENE_SEED = 900000  # the rendered scenes that runtimes are compared on: seeds no evaluation, dataset or test uses


@dataclass
class _Setup:
    detector: object  # ranet.detector.GraspDetector (fp32): pre- and post-processing
    model: torch.nn.Module  # the checkpoint's network (not folded)
    size: int
    onnx: bytes | None  # one export shared by the ONNX runtimes


def render_frames(n_scenes: int, seed: int = SCENE_SEED) -> Iterator[object]:
    """``n_scenes`` rendered overhead frames (``scenes.camera.RgbdFrame``): ``single`` and ``clutter`` scenes in
    turn with 1-5 objects, as the benchmark suite's agreement test renders them."""
    from scenes.camera import Camera
    from scenes.scene import CAMERA_NAME, IMAGE_SIZE, build_scene

    for i in range(n_scenes):
        scene = build_scene("clutter" if i % 2 else "single", rng=seed + i, n_objects=1 + (i % 5))
        cam = Camera(scene.model, CAMERA_NAME, IMAGE_SIZE, IMAGE_SIZE)
        try:
            yield cam.render(scene.data)
        finally:
            cam.close()


def _setup(checkpoint, runtimes: Sequence[str]) -> _Setup:
    from ranet.checkpoint import load_checkpoint
    from ranet.detector import GraspDetector
    from ranet.runtimes import check_runtime, runtime_onnx

    for name in runtimes:
        check_runtime(name)
    ckpt = load_checkpoint(checkpoint)
    det = GraspDetector(ckpt.model, precision="fp32", normalization=ckpt.normalization)
    size = ckpt.normalization.size
    onnx = runtime_onnx(ckpt.model, size) if any(not r.startswith("torch_") for r in runtimes) else None
    return _Setup(det, ckpt.model, size, onnx)


def _runtimes(setup: _Setup, names: Sequence[str], num_threads: int | None = None) -> dict:
    from ranet.runtimes import make_runtime

    return {n: make_runtime(n, setup.model, setup.size, num_threads, onnx_model=setup.onnx) for n in names}


def _check_names(runtimes: Sequence[str]) -> list[str]:
    names = list(dict.fromkeys(runtimes))
    if not names:
        raise StudyError("give at least one runtime")
    return names


def best_grasp(detector, runtime, frame):
    """The best grasp (original image pixels) of ``frame`` with ``runtime`` doing the forward pass, or None;
    plus the raw (4, S, S) maps."""
    from ranet.detector import DetectorMaps
    from ranet.export import MAP_NAMES
    from ranet.postprocess import filter_maps

    x, m = detector.input_tensor(frame.rgb, frame.depth)
    out = runtime(x)[0].numpy()
    raw = dict(zip(MAP_NAMES, out, strict=True))
    maps = DetectorMaps(raw, filter_maps(raw["quality"], raw["cos"], raw["sin"], raw["width"],
                                         detector.postprocess), m)
    grasps = detector.grasps_in_image(maps, 1)
    return (grasps[0] if grasps else None), out


def grasp_offset(a, b) -> tuple[float, float]:
    """Centre distance [px] and angle difference [deg, modulo 180°] of two grasps."""
    px = math.hypot(a.center[0] - b.center[0], a.center[1] - b.center[1])
    deg = abs(math.degrees((a.angle - b.angle + math.pi / 2) % math.pi - math.pi / 2))
    return px, deg


def runtime_agreement(n_scenes: int, checkpoint=None, runtimes: Sequence[str] = ("torch_bf16",),
                      seed: int = SCENE_SEED, num_threads: int | None = None) -> dict:
    """For each runtime, the share of ``n_scenes`` rendered scenes whose best grasp is within 2 px and 10° of
    torch fp32's (both none also agrees), the worst offsets among scenes where both found one, and the largest
    absolute difference of the raw maps."""
    if not isinstance(n_scenes, int) or n_scenes < 1:
        raise StudyError(f"n_scenes must be a positive integer, got {n_scenes!r}")
    names = _check_names(runtimes)
    setup = _setup(checkpoint, [REFERENCE, *names])
    rts = _runtimes(setup, list(dict.fromkeys([REFERENCE, *names])), num_threads)
    rows = {n: {"agree": 0, "worst_px": 0.0, "worst_deg": 0.0, "max_abs_diff": 0.0} for n in names}
    for frame in render_frames(n_scenes, seed):
        ref, ref_maps = best_grasp(setup.detector, rts[REFERENCE], frame)
        for n in names:
            g, maps = best_grasp(setup.detector, rts[n], frame)
            row = rows[n]
            row["max_abs_diff"] = max(row["max_abs_diff"], float(np.abs(maps - ref_maps).max()))
            if ref is None or g is None:
                row["agree"] += ref is None and g is None
                continue
            px, deg = grasp_offset(ref, g)
            row["worst_px"], row["worst_deg"] = max(row["worst_px"], px), max(row["worst_deg"], deg)
            row["agree"] += px <= AGREE_PX and deg <= AGREE_DEG
    out = {}
    for n, row in rows.items():
        agree = row.pop("agree")
        out[n] = {"agreement": agree / n_scenes, **row}
    return {"scenes": n_scenes, "reference": REFERENCE, "threshold": {"px": AGREE_PX, "deg": AGREE_DEG},
            "runtimes": out}


def runtime_latency(checkpoint=None, runtimes: Sequence[str] = ("torch_fp32", "torch_bf16"), runs: int = 50,
                    warmup: int = 10, num_threads: int | None = None, seed: int = 1) -> dict:
    """Median and p90 latency [ms] of one forward pass (batch 1, the checkpoint's input size) per runtime, in
    this process on the same input with the same number of threads; the runtimes take turns (one call each per
    run), so a slower or busier stretch of the machine weighs on all of them alike."""
    if not isinstance(runs, int) or runs < 1 or not isinstance(warmup, int) or warmup < 0:
        raise StudyError(f"runs must be >= 1 and warmup >= 0, got {runs!r}, {warmup!r}")
    names = _check_names(runtimes)
    setup = _setup(checkpoint, names)
    rts = _runtimes(setup, names, num_threads)
    x = torch.randn(1, setup.model.config.in_channels, setup.size, setup.size,
                    generator=torch.Generator().manual_seed(seed))
    for rt in rts.values():
        for _ in range(warmup):
            rt(x)
    times: dict[str, list[float]] = {n: [] for n in rts}
    for _ in range(runs):
        for n, rt in rts.items():
            t0 = time.perf_counter()
            rt(x)
            times[n].append((time.perf_counter() - t0) * 1e3)
    rows = {n: {"median_ms": float(np.median(t)), "p90_ms": float(np.percentile(t, 90)),
                "threads": rts[n].num_threads} for n, t in times.items()}
    return {"size": setup.size, "batch": 1, "runs": runs, "warmup": warmup, "torch": torch.__version__,
            "runtimes": rows}


def verify_onnx(onnx_path: str, checkpoint=None, n_scenes: int = 5, seed: int = SCENE_SEED) -> dict:
    """An exported ONNX file run by onnxruntime against torch fp32 on ``n_scenes`` rendered frames: the largest
    absolute map difference and, per scene, whether the best grasp is identical (same peak pixel, angle within
    1°)."""
    from ranet.runtimes import make_runtime

    if not isinstance(n_scenes, int) or n_scenes < 1:
        raise StudyError(f"n_scenes must be a positive integer, got {n_scenes!r}")
    setup = _setup(checkpoint, [REFERENCE, "onnxruntime"])
    try:
        with open(onnx_path, "rb") as f:
            data = f.read()
    except OSError as exc:
        raise StudyError(f"cannot read ONNX model {onnx_path!r}: {exc.strerror}") from None
    ref_rt = make_runtime(REFERENCE, setup.model, setup.size)
    ort_rt = make_runtime("onnxruntime", setup.model, setup.size, onnx_model=data)
    worst, identical = 0.0, []
    for frame in render_frames(n_scenes, seed):
        a, ma = best_grasp(setup.detector, ref_rt, frame)
        b, mb = best_grasp(setup.detector, ort_rt, frame)
        worst = max(worst, float(np.abs(ma - mb).max()))
        if a is None or b is None:
            identical.append(a is None and b is None)
        else:
            px, deg = grasp_offset(a, b)
            identical.append(px < 1e-6 and deg <= IDENTICAL_DEG)
    return {"scenes": n_scenes, "max_abs_diff": worst, "best_grasp_identical": identical,
            "all_identical": all(identical)}


def format_agreement(result: dict) -> str:
    return "\n".join(f"{n:14s} best grasp within {result['threshold']['px']:g} px / {result['threshold']['deg']:g}"
                     f" deg of {result['reference']}: {100 * r['agreement']:5.1f} % of {result['scenes']} scenes"
                     f"  (worst {r['worst_px']:.1f} px, {r['worst_deg']:.1f} deg; max |map diff| "
                     f"{r['max_abs_diff']:.2e})" for n, r in result["runtimes"].items())


def format_latency(result: dict) -> str:
    return "\n".join(f"{n:14s} median {r['median_ms']:7.2f} ms  p90 {r['p90_ms']:7.2f} ms  ({r['threads']} threads)"
                     for n, r in result["runtimes"].items())
