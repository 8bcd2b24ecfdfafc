"""The MCAP writer of episode logs (:class:`EpisodeRecorder`): one round, one file (see :mod:`.schema`)."""

from __future__ import annotations

import dataclasses
import hashlib
import importlib.metadata
import json
import os
import time

import numpy as np

from pipelines.recording.channels import Channels
from pipelines.recording.encoding import StateEncoder
from pipelines.recording.errors import LogError
from pipelines.recording.guard import GuardedFile, restore_sigterm, sigterm_to_exit, track, untrack
from pipelines.recording.schema import (
    CHUNK_SIZE,
    FLUSH_EVERY_S,
    FORMAT,
    FORMAT_VERSION,
    INITIAL_STATE_ATTACHMENT,
    MODEL_ATTACHMENT,
    STEP_LAYOUT,
    TF_RATE_HZ,
    _mj,
)


def package_versions() -> dict[str, str]:
    """Versions of the packages that decide what a round does."""
    out = {}
    for name, dist in (("mujoco", "mujoco"), ("numpy", "numpy"), ("torch", "torch"), ("foxglove-sdk", "foxglove-sdk"),
                       ("mcap", "mcap"), ("ranet-grasp", "ranet-grasp")):
        try:
            out[name] = importlib.metadata.version(dist)
        except importlib.metadata.PackageNotFoundError:
            continue
    if "ranet-grasp" not in out:
        out["ranet-grasp"] = _pyproject_version() or "unknown"
    return out


def _pyproject_version() -> str | None:
    path = os.path.join(os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__)))), "pyproject.toml")
    try:
        import tomllib

        with open(path, "rb") as f:
            return str(tomllib.load(f)["project"]["version"])
    except (OSError, KeyError, ImportError, ValueError):
        return None


def file_sha256(path: str) -> str:
    h = hashlib.sha256()
    with open(path, "rb") as f:
        for block in iter(lambda: f.read(1 << 20), b""):
            h.update(block)
    return h.hexdigest()


def round_metadata(cfg) -> dict:
    """Metadata of a round from its ``RoundConfig`` (seed, scene, planner, checkpoint and its sha256)."""
    d = dataclasses.asdict(cfg) if dataclasses.is_dataclass(cfg) else dict(cfg)
    ckpt = d.get("checkpoint")
    if ckpt and os.path.isfile(ckpt):
        d["checkpoint_sha256"] = file_sha256(ckpt)
    critic = cfg.resolved_critic() if hasattr(cfg, "resolved_critic") else None
    if critic is not None:  # the grasp critic that ordered the candidates (the shipped one by default)
        from ranet.critic import critic_sha256

        d["critic_used"] = critic
        d["critic_sha256"] = critic_sha256(critic)
    cal = cfg.resolved_calibrator() if hasattr(cfg, "resolved_calibrator") else None
    if cal is not None:  # the calibrator whose P is the recorded quality
        d["calibrator_used"] = cal
        d["calibrator_sha256"] = file_sha256(cal)
    return d


class EpisodeRecorder:
    """Writes one round to one MCAP file (a context manager).

    ``EpisodeRecorder(path, model, data, metadata)`` stores the compiled model and the current full state of
    ``data`` as the initial state. Then call ``frame``, ``candidates``, ``maps``, ``step`` (after every
    ``mj_step``), ``attempt`` and ``state_reset`` (after any direct write to the state) as the round goes.

    ``state_every``: log the state with every n-th step (1: every step; the controls are always logged).
    ``handle_sigterm``: turn SIGTERM into ``SystemExit`` while the file is open (main thread only) so the
    file is closed properly when the process is terminated.

    What goes where: the file guard, the exit and SIGTERM handling in :mod:`.guard`; the topics and their
    messages in :mod:`.channels`; the state records in :mod:`.encoding`; here, the file's life (open, metadata,
    flush, close) and the recorder API.
    """

    def __init__(self, path, model, data, metadata: dict | None = None, *, camera: str = "overhead",
                 state_every: int = 1, tf_rate_hz: float = TF_RATE_HZ, flush_every_s: float = FLUSH_EVERY_S,
                 allow_overwrite: bool = True, handle_sigterm: bool = True):
        if int(state_every) < 1:
            raise LogError(f"state_every must be a positive integer, got {state_every}")
        self.path = os.fspath(path)
        self.model, self.data = model, data
        self.camera = camera
        self.state_every = int(state_every)
        self._dt = float(model.opt.timestep)
        self._tf_every = max(1, int(round(1.0 / (tf_rate_hz * self._dt))))
        self._flush_every = max(1, int(round(flush_every_s / self._dt)))
        self.n_steps = 0
        self.n_frames = 0
        self.n_attempts = 0
        self.n_resets = 0
        self.n_auto_resets = 0
        self._last_frame = None
        self._last_frame_ts = None
        self._closed = False
        self._write_failed: Exception | None = None  # the first failed write (disk full, file size limit)
        self._old_sigterm = None
        self._pid = os.getpid()
        self._state = StateEncoder(model, data, self.state_every)
        self._t0_ns = time.time_ns() - int(round(float(data.time) * 1e9))
        self._open(allow_overwrite)
        self._write_header(metadata)
        self._ch = Channels(self._ctx, model, self._state.n_step_state, self._state.n_input, camera)
        self._log_reset("initial")
        t_ns = self._t_ns(data)
        self._ch.log_tf(data, t_ns)
        self._ch.log_joints(data, t_ns)
        if handle_sigterm:
            self._old_sigterm = sigterm_to_exit()

    def _open(self, allow_overwrite: bool) -> None:
        import foxglove

        self._ctx = foxglove.Context()
        opts = foxglove.mcap.MCAPWriteOptions(chunk_size=CHUNK_SIZE)
        try:
            self._file = GuardedFile(self.path, allow_overwrite)
        except OSError as exc:
            raise LogError(f"cannot write log {self.path!r}: {exc.strerror or exc}") from None
        try:
            self._writer = foxglove.open_mcap(self._file, context=self._ctx, writer_options=opts)
        except Exception as exc:  # the SDK raises its own error types for I/O problems
            self._file.close()
            raise LogError(f"cannot write log {self.path!r}: {exc}") from None
        track(self)

    def _write_header(self, metadata: dict | None) -> None:
        """The episode's metadata, what replay needs to re-simulate, the compiled model and the initial state."""
        mj, model, st = _mj(), self.model, self._state
        now = time.time_ns()
        meta = dict(metadata or {})
        meta.setdefault("versions", package_versions())
        meta["format"], meta["format_version"] = FORMAT, FORMAT_VERSION
        meta["recorded_at_ns"] = now
        self._writer.write_metadata("episode", {k: v if isinstance(v, str) else json.dumps(v, default=str)
                                                for k, v in meta.items()})
        self._writer.write_metadata("replay", {
            "format": FORMAT, "format_version": str(FORMAT_VERSION),
            "timestep": repr(self._dt), "nq": str(model.nq), "nv": str(model.nv), "nu": str(model.nu),
            "na": str(model.na), "step_state_sig": str(st.step_sig), "input_sig": str(st.input_sig),
            "full_state_sig": str(st.full_sig), "state_every": str(self.state_every),
            "step_layout": STEP_LAYOUT, "t0_ns": str(self._t0_ns),
        })
        mjb = np.zeros(mj.mj_sizeModel(model), dtype=np.uint8)
        mj.mj_saveModel(model, None, mjb)
        self._writer.attach(log_time=now, create_time=now, name=MODEL_ATTACHMENT, media_type="application/x-mujoco-mjb",
                            data=mjb.tobytes())
        self._writer.attach(log_time=now, create_time=now, name=INITIAL_STATE_ATTACHMENT,
                            media_type="application/octet-stream", data=st.cur.astype("<f8").tobytes())

    # -- helpers ----------------------------------------------------------------------------------------
    def _t_ns(self, data) -> int:
        return self._t0_ns + int(round(float(data.time) * 1e9))

    def _log_reset(self, reason: str) -> None:
        """Log the last captured state as the state after ``self.n_steps`` steps."""
        msg, t = self._state.reset(self.n_steps, reason)
        self._ch.reset.log(msg, log_time=self._t0_ns + int(round(t * 1e9)))
        self.n_resets += 1

    def _sync_state(self, data, reason: str) -> None:
        """Log a reset if the state of ``data`` differs from the last one logged (exact comparison)."""
        if self._state.changed_outside_step(data):
            self._log_reset(reason)

    # -- the recorder API -------------------------------------------------------------------------------
    def step(self, data) -> None:
        """Call after every ``mj_step``: logs the controls used (and the state, every ``state_every`` steps)."""
        if self._closed:
            return
        if self._file.error is not None:  # a write failed: stop now with the error, not at the next flush
            self._flush()
        self.n_steps += 1
        n = self.n_steps
        record, t, jump = self._state.step(data, n)
        self._ch.step.log(record, log_time=self._t0_ns + int(round(t * 1e9)))
        # Something other than mj_step changed the state before this step (e.g. a teleport without
        # state_reset): keep the log replayable by storing the state after this step.
        if jump:
            self.n_auto_resets += 1
            self._log_reset("auto: untracked state change before this step")
        if n % self._tf_every == 0:
            t_ns = self._t_ns(data)
            self._ch.log_tf(data, t_ns)
            self._ch.log_joints(data, t_ns)
        if n % self._flush_every == 0:
            self._flush()

    def state_reset(self, data) -> None:
        """Call after writing the state directly (teleport, park, reset): logs the full state for replay."""
        if self._closed:
            return
        self._state.capture(data)
        self._log_reset("state_reset")
        t_ns = self._t_ns(data)
        self._ch.log_tf(data, t_ns)
        self._ch.log_joints(data, t_ns)

    def frame(self, frame, data) -> None:
        """Log an observation (``scenes.camera.RgbdFrame``) rendered from ``data``."""
        if self._closed:
            return
        self._sync_state(data, "sync: state changed outside mj_step (found at a frame)")
        t_ns = self._t_ns(data)
        self._ch.log_frame(frame, t_ns)
        self._ch.log_tf(data, t_ns, extra=(f"{self.camera}_optical", np.asarray(frame.T_world_cam, dtype=float)))
        self._last_frame, self._last_frame_ts = frame, t_ns
        self.n_frames += 1
        self._flush()  # what came before this observation survives a crash

    def _frame_t_ns(self) -> int:
        return self._last_frame_ts if self._last_frame_ts is not None else self._t_ns(self.data)

    def maps(self, quality, angle, width) -> None:
        """Log the network's quality / angle [rad] / width [px] maps (float32 HxW) of the last frame."""
        if self._closed:
            return
        self._ch.log_maps(quality, angle, width, self._frame_t_ns())

    def candidates(self, grasps) -> None:
        """Log grasp candidates (``GraspPose``, best first) as rotated rectangles + labels on the image."""
        if self._closed:
            return
        self._ch.log_candidates(grasps, self._last_frame, self._frame_t_ns())

    def attempt(self, attempt) -> None:
        """Log one attempt's result on ``/events`` and its chosen grasp on ``/grasp/chosen``."""
        if self._closed:
            return
        ev = dataclasses.asdict(attempt) if dataclasses.is_dataclass(attempt) else dict(attempt)
        ev["result"] = "success" if ev.get("success") else "failure"
        ev["time"] = float(self.data.time)
        ev["step"] = self.n_steps
        t_ns = self._t_ns(self.data)
        self._ch.events.log(json.loads(json.dumps(ev, default=_json_default)), log_time=t_ns)
        self.n_attempts += 1
        grasp = ev.get("grasp")
        if grasp and "position" in grasp:
            self._ch.log_chosen(grasp, t_ns)
        self._flush()

    def _flush(self) -> None:
        """Write the buffered messages out; a failed write (disk full, file size limit) is a :class:`LogError`
        and the file keeps what was flushed before (it reads as a log cut short)."""
        try:
            self._writer.flush()
        except Exception as exc:  # the SDK raises its own error types for I/O problems
            self._write_failed = exc
        if self._file.error is not None and self._write_failed is None:
            self._write_failed = self._file.error
        if self._write_failed is not None:
            raise LogError(f"cannot write log {self.path!r} (disk full or file too large?): "
                           f"{getattr(self._write_failed, 'strerror', None) or self._write_failed}") from None

    def objects_ended(self, ended: list[dict]) -> None:
        """Log where each object ended (``--place bin``: in the bin, on the table or on the floor)."""
        if self._closed:
            return
        self._ch.ended.log({"objects": ended, "step": self.n_steps}, log_time=self._t_ns(self.data))
        self._flush()

    # -- closing ----------------------------------------------------------------------------------------
    def close(self, reason: str = "closed") -> None:
        """Finish the file (idempotent). Safe to call from ``atexit`` or after an exception."""
        if self._closed:
            return
        self._closed = True
        untrack(self)
        earlier = failed = self._write_failed  # a flush already failed: that error is reported
        try:
            if failed is None:
                self._writer.write_metadata("episode_end", {
                    "status": reason, "steps": str(self.n_steps), "frames": str(self.n_frames),
                    "attempts": str(self.n_attempts), "resets": str(self.n_resets),
                    "auto_resets": str(self.n_auto_resets), "sim_time": repr(float(self.data.time)),
                })
        except Exception as exc:
            failed = exc
        try:
            self._writer.close()
        except Exception as exc:
            failed = failed or exc
        finally:
            self._file.close()
            failed = failed or self._file.error
            restore_sigterm(self._old_sigterm)
            self._old_sigterm = None
        if failed is not None and earlier is None:
            raise LogError(f"cannot finish log {self.path!r} (disk full or file too large?): "
                           f"{getattr(failed, 'strerror', None) or failed}")

    def __enter__(self) -> EpisodeRecorder:
        return self

    def __exit__(self, exc_type, exc, tb) -> None:
        self.close("closed" if exc_type is None else f"interrupted: {exc_type.__name__}")


def _json_default(o):
    if isinstance(o, np.ndarray):
        return o.tolist()
    if isinstance(o, np.generic):
        return o.item()
    return str(o)
