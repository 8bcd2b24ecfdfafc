"""Replaying episode logs: bit-exact re-simulation (:func:`verify`) and a text summary (videos: :mod:`.video`)."""

from __future__ import annotations

import math
import os
from dataclasses import dataclass, field

import numpy as np

from pipelines.recording.errors import LogError
from pipelines.recording.reader import EpisodeLog
from pipelines.recording.schema import INITIAL_STATE_ATTACHMENT

DEFAULT_CAMERA = "overhead"


@dataclass
class VerifyResult:
    steps: int = 0  # steps re-simulated
    compared: int = 0  # logged states compared
    max_abs_diff: float = 0.0
    first_mismatch_step: int | None = None
    resets: int = 0  # logged full states restored (initial one included)
    unverified_steps: list[int] = field(default_factory=list)  # steps followed by an untracked state change
    ok: bool = True

    def line(self) -> str:
        res = "OK" if self.ok else "MISMATCH"
        s = (f"verify: {res}: {self.steps} steps re-simulated, {self.compared} logged states compared,"
             f" max abs difference {self.max_abs_diff:.3g}, {self.resets} logged states restored")
        if self.first_mismatch_step is not None:
            s += f", first mismatch at step {self.first_mismatch_step}"
        if self.unverified_steps:
            s += f", {len(self.unverified_steps)} step(s) not checkable (untracked state change)"
        return s


@dataclass
class ReplayResult:
    log: EpisodeLog
    verify: VerifyResult | None = None
    video_frames: int = 0


def _resets_by_step(log: EpisodeLog) -> dict[int, list]:
    out: dict[int, list] = {}
    for r in log.resets:
        out.setdefault(r.step, []).append(r)
    return out


def _initial(log: EpisodeLog, mj, m, d, full_sig: int) -> list:
    """Restore the state before the first step; return the resets applied at step 0."""
    at0 = [r for r in log.resets if r.step == 0]
    if not at0 and log.initial_state is None:
        what = "a corrupt" if INITIAL_STATE_ATTACHMENT in log.corrupt_attachments else "no"
        raise LogError(f"{log.path}: the log holds {what} initial state")
    if not at0:
        mj.mj_setState(m, d, log.initial_state, full_sig)
    for r in at0:
        mj.mj_setState(m, d, r.state, full_sig)
    return at0


def _sigs(log: EpisodeLog) -> tuple[int, int, int]:
    rp = log.replay
    try:
        return int(rp["step_state_sig"]), int(rp["input_sig"]), int(rp["full_state_sig"])
    except (KeyError, ValueError, TypeError) as exc:
        raise LogError(f"{log.path}: the replay metadata has no valid state signatures "
                       f"(step_state_sig, input_sig, full_state_sig): {type(exc).__name__} {exc}") from None


def verify(log: EpisodeLog, tolerance: float = 0.0) -> VerifyResult:
    """Re-simulate ``log`` from its initial state with its controls and compare the logged states."""
    import mujoco as mj

    m = log.load_model()
    d = mj.MjData(m)
    step_sig, input_sig, full_sig = _sigs(log)
    res = VerifyResult()
    res.resets = len(_initial(log, mj, m, d, full_sig))
    resets = _resets_by_step(log)
    buf = np.zeros(mj.mj_stateSize(m, step_sig))
    expected = 1
    for rec in log.steps:
        if rec.step != expected:
            raise LogError(f"{log.path}: step {expected} is missing from the log (found step {rec.step})")
        expected += 1
        if rec.ctrl.size != m.nu:
            raise LogError(f"{log.path}: step {rec.step} has {rec.ctrl.size} controls, the model {m.nu}")
        d.ctrl[:] = rec.ctrl
        if rec.inputs is not None:
            mj.mj_setState(m, d, rec.inputs, input_sig)
        mj.mj_step(m, d)
        res.steps += 1
        here = resets.get(rec.step, [])
        untracked = any(r.auto for r in here)
        if untracked:
            res.unverified_steps.append(rec.step)
        elif rec.state is not None:
            mj.mj_getState(m, d, buf, step_sig)
            diff = float(np.max(np.abs(buf - rec.state))) if buf.size else 0.0
            diff = max(diff, abs(float(d.time) - rec.time))
            if not math.isfinite(diff):
                diff = math.inf
            res.compared += 1
            if diff > res.max_abs_diff:
                res.max_abs_diff = diff
            if diff > tolerance and res.first_mismatch_step is None:
                res.first_mismatch_step = rec.step
        for r in here:
            mj.mj_setState(m, d, r.state, full_sig)
            res.resets += 1
    res.ok = res.first_mismatch_step is None
    return res


def summary_lines(log: EpisodeLog) -> list[str]:
    md = log.metadata
    size = os.path.getsize(log.path)
    status = "complete" if log.truncated is None else f"TRUNCATED ({log.truncated})"
    lines = [f"log: {log.path} ({size / 1e6:.2f} MB, {status})"]
    keys = ("scene", "planner", "seed", "objects", "checkpoint", "checkpoint_sha256")
    lines.append("round: " + " ".join(f"{k}={md[k]}" for k in keys if md.get(k) is not None))
    if isinstance(md.get("versions"), dict):
        lines.append("versions: " + " ".join(f"{k}={v}" for k, v in md["versions"].items()))
    sim_t = log.steps[-1].time if log.steps else 0.0
    auto = sum(r.auto for r in log.resets)
    lines.append(f"steps: {len(log.steps)} (sim {sim_t:.2f} s), frames: {log.topics.get('/camera/rgb', 0)},"
                 f" state resets: {len(log.resets)} ({auto} untracked), attempts: {len(log.events)}")
    totals: dict[str, float] = {}
    for ev in log.events:
        t = ev.get("timings") or {}
        for k, v in t.items():
            totals[k] = totals.get(k, 0.0) + float(v)
        res = "success" if ev.get("success") else f"failure ({ev.get('reason') or '?'})"
        timing = ", ".join(f"{k} {float(v):.2f}" for k, v in t.items() if k != "total")
        lines.append(f"attempt {ev.get('index', '?')}: {res:<22} object={ev.get('object') or '-'}"
                     f" shape={ev.get('shape') or '-'} tried={ev.get('candidates_tried', 0)}"
                     f" t={float(t.get('total', 0.0)):.2f}s ({timing})")
    n_ok = sum(bool(ev.get("success")) for ev in log.events)
    if log.events:
        lines.append(f"result: {n_ok}/{len(log.events)} grasps succeeded")
        lines.append("timings [s]: " + ", ".join(f"{k} {v:.2f}" for k, v in totals.items()))
    if log.end is not None:
        lines.append(f"recorder: {log.end.get('status', '?')}")
    return lines
