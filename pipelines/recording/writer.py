"""The MCAP writer of episode logs (:class:`EpisodeRecorder`): one round, one file (see :mod:`.schema`)."""

from __future__ import annotations

import atexit
import base64
import dataclasses
import hashlib
import importlib.metadata
import json
import os
import signal
import threading
import time
import weakref

import numpy as np

from pipelines.recording.errors import LogError
from pipelines.recording.schema import (
    _JSON_OBJECT,
    CHUNK_SIZE,
    ENDED_TOPIC,
    FLAG_INPUTS,
    FLAG_STATE,
    FLUSH_EVERY_S,
    FORMAT,
    FORMAT_VERSION,
    INITIAL_STATE_ATTACHMENT,
    MODEL_ATTACHMENT,
    RESET_TOPIC,
    STEP_ENCODING,
    STEP_HEADER,
    STEP_LAYOUT,
    STEP_SCHEMA,
    STEP_TOPIC,
    TF_RATE_HZ,
    _grasp_rectangle,
    _index,
    _mj,
    _sigs,
    _sub_slices,
    mj_quat_to_xyzw,
)
from robot.ik import top_down_quat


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
    return d


_OPEN: weakref.WeakSet = weakref.WeakSet()


class _GuardedFile:
    """The MCAP file as the SDK's writer sees it: the first failed write (disk full, file size limit) is kept
    in ``error`` and every later write or seek only moves a virtual position, so the SDK neither fails nor
    prints per message; the recorder then stops with one :class:`LogError`, and the file keeps its valid prefix."""

    def __init__(self, path: str, allow_overwrite: bool):
        self._f = open(path, "wb" if allow_overwrite else "xb")  # noqa: SIM115 - closed in close()
        self.error: OSError | None = None
        self._pos = self._size = 0  # the virtual position and size once a write failed

    def _fail(self, exc: OSError, at: int | None = None) -> None:
        self.error = exc
        if at is None:
            try:
                at = self._f.tell()
            except (OSError, ValueError):
                at = 0
        self._pos = self._size = at

    def write(self, data) -> int:
        if self.error is None:
            start = self._f.tell()
            try:
                return self._f.write(data)
            except OSError as exc:
                self._fail(exc, start)
        self._pos += len(data)
        self._size = max(self._size, self._pos)
        return len(data)

    def seek(self, offset: int, whence: int = 0) -> int:
        if self.error is None:
            try:
                return self._f.seek(offset, whence)
            except OSError as exc:
                self._fail(exc)
        self._pos = offset + (0, self._pos, self._size)[whence]
        return self._pos

    def tell(self) -> int:
        return self._f.tell() if self.error is None else self._pos

    def flush(self) -> None:
        if self.error is None:
            try:
                self._f.flush()
            except OSError as exc:
                self._fail(exc)

    def close(self) -> None:
        try:
            self._f.close()
        except OSError as exc:
            self.error = self.error or exc


def _close_all_open() -> None:
    for rec in list(_OPEN):
        if rec._pid == os.getpid():  # a forked child never finishes its parent's file
            rec.close(reason="closed at interpreter exit")


atexit.register(_close_all_open)


class EpisodeRecorder:
    """Writes one round to one MCAP file (a context manager).

    ``EpisodeRecorder(path, model, data, metadata)`` stores the compiled model and the current full state of
    ``data`` as the initial state. Then call ``frame``, ``candidates``, ``maps``, ``step`` (after every
    ``mj_step``), ``attempt`` and ``state_reset`` (after any direct write to the state) as the round goes.

    ``state_every``: log the state with every n-th step (1: every step; the controls are always logged).
    ``handle_sigterm``: turn SIGTERM into ``SystemExit`` while the file is open (main thread only) so the
    file is closed properly when the process is terminated.
    """

    def __init__(self, path, model, data, metadata: dict | None = None, *, camera: str = "overhead",
                 state_every: int = 1, tf_rate_hz: float = TF_RATE_HZ, flush_every_s: float = FLUSH_EVERY_S,
                 allow_overwrite: bool = True, handle_sigterm: bool = True):
        import foxglove
        from foxglove import channels as fc

        mj = _mj()
        if int(state_every) < 1:
            raise LogError(f"state_every must be a positive integer, got {state_every}")
        self.path = os.fspath(path)
        self.model, self.data = model, data
        self.camera = camera
        self.state_every = int(state_every)
        self._dt = float(model.opt.timestep)
        self._tf_every = max(1, int(round(1.0 / (tf_rate_hz * self._dt))))
        self._flush_every = max(1, int(round(flush_every_s / self._dt)))
        self._check_continuity = int(model.opt.integrator) != int(mj.mjtIntegrator.mjINT_RK4)
        self._step_sig, self._input_sig, self._full_sig, self._cont_sig = _sigs()
        self._slices = _sub_slices(model, self._full_sig)
        self._n_full = mj.mj_stateSize(model, self._full_sig)
        self._cur = np.zeros(self._n_full)
        self._prev = np.zeros(self._n_full)
        self._vtmp = np.zeros(model.nv)
        self._tmp_cont = np.zeros(mj.mj_stateSize(model, self._cont_sig))
        s = self._slices
        S = mj.mjtState
        self._sl_time = s[int(S.mjSTATE_TIME)]
        self._sl_qpos = s[int(S.mjSTATE_QPOS)]
        self._sl_qvel = s[int(S.mjSTATE_QVEL)]
        self._sl_ctrl = s[int(S.mjSTATE_CTRL)]
        self._step_idx = [sl for bit, sl in s.items() if self._step_sig & bit]
        self._input_idx = [sl for bit, sl in s.items() if self._input_sig & bit]
        self._cont_idx = [sl for bit, sl in s.items() if self._cont_sig & bit]
        self._step_ix = _index(self._step_idx)
        self._input_ix = _index(self._input_idx)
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

        mj.mj_getState(model, data, self._cur, self._full_sig)
        self._prev[:] = self._cur
        self._inputs_prev_b = self._cur[self._input_ix].tobytes()
        self._t0_ns = time.time_ns() - int(round(float(data.time) * 1e9))

        self._ctx = foxglove.Context()
        opts = foxglove.mcap.MCAPWriteOptions(chunk_size=CHUNK_SIZE)
        try:
            self._file = _GuardedFile(self.path, allow_overwrite)
        except OSError as exc:
            raise LogError(f"cannot write log {self.path!r}: {exc.strerror or exc}") from None
        try:
            self._writer = foxglove.open_mcap(self._file, context=self._ctx, writer_options=opts)
        except Exception as exc:  # the SDK raises its own error types for I/O problems
            self._file.close()
            raise LogError(f"cannot write log {self.path!r}: {exc}") from None
        _OPEN.add(self)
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
            "na": str(model.na), "step_state_sig": str(self._step_sig), "input_sig": str(self._input_sig),
            "full_state_sig": str(self._full_sig), "state_every": str(self.state_every),
            "step_layout": STEP_LAYOUT, "t0_ns": str(self._t0_ns),
        })
        mjb = np.zeros(mj.mj_sizeModel(model), dtype=np.uint8)
        mj.mj_saveModel(model, None, mjb)
        self._writer.attach(log_time=now, create_time=now, name=MODEL_ATTACHMENT, media_type="application/x-mujoco-mjb",
                            data=mjb.tobytes())
        self._writer.attach(log_time=now, create_time=now, name=INITIAL_STATE_ATTACHMENT,
                            media_type="application/octet-stream", data=self._cur.astype("<f8").tobytes())

        c = self._ctx
        self._ch_rgb = fc.RawImageChannel("/camera/rgb", context=c)
        self._ch_depth = fc.RawImageChannel("/camera/depth", context=c)
        self._ch_calib = fc.CameraCalibrationChannel("/camera/calibration", context=c)
        self._ch_maps = {k: fc.RawImageChannel(f"/ranet/{k}", context=c) for k in ("quality", "angle", "width")}
        self._ch_cands = fc.ImageAnnotationsChannel("/grasps/candidates", context=c)
        self._ch_chosen = fc.PoseInFrameChannel("/grasp/chosen", context=c)
        self._ch_tf = fc.FrameTransformsChannel("/tf", context=c)
        self._ch_joints = foxglove.Channel("/joint_states", schema=_JSON_OBJECT | {"title": "ranet.JointStates"},
                                           context=c)
        self._ch_events = foxglove.Channel("/events", schema=_JSON_OBJECT | {"title": "ranet.Attempt"}, context=c)
        self._ch_ended = foxglove.Channel(ENDED_TOPIC, schema=_JSON_OBJECT | {"title": "ranet.ObjectsEnded"},
                                          context=c)
        self._ch_reset = foxglove.Channel(RESET_TOPIC, schema=_JSON_OBJECT | {"title": "ranet.StateReset"},
                                          context=c)
        self._ch_step = foxglove.Channel(
            STEP_TOPIC, message_encoding=STEP_ENCODING,
            schema=foxglove.Schema(name=STEP_SCHEMA, encoding="", data=STEP_LAYOUT.encode()),
            metadata={"nu": str(model.nu), "n_state": str(mj.mj_stateSize(model, self._step_sig)),
                      "n_input": str(mj.mj_stateSize(model, self._input_sig)), "layout": STEP_LAYOUT},
            context=c)
        self._names()
        self._log_reset("initial")
        self._log_tf(data)
        self._log_joints(data)
        if handle_sigterm and threading.current_thread() is threading.main_thread():
            try:
                self._old_sigterm = signal.signal(signal.SIGTERM, _sigterm_to_exit)
            except (ValueError, OSError):
                self._old_sigterm = None

    # -- names ------------------------------------------------------------------------------------------
    def _names(self) -> None:
        mj, m = _mj(), self.model
        OBJ = mj.mjtObj

        def name(obj, i, prefix):
            return mj.mj_id2name(m, obj, i) or f"{prefix}{i}"

        self._body_names = [name(OBJ.mjOBJ_BODY, i, "body") for i in range(m.nbody)]
        self._body_names[0] = "world"
        self._cam_frames = [name(OBJ.mjOBJ_CAMERA, i, "camera") + "_optical" for i in range(m.ncam)]
        scalar = (int(mj.mjtJoint.mjJNT_HINGE), int(mj.mjtJoint.mjJNT_SLIDE))
        self._joints = [j for j in range(m.njnt) if int(m.jnt_type[j]) in scalar]
        self._joint_names = [name(OBJ.mjOBJ_JOINT, j, "joint") for j in self._joints]
        self._joint_qadr = np.array([m.jnt_qposadr[j] for j in self._joints], dtype=int)
        self._joint_vadr = np.array([m.jnt_dofadr[j] for j in self._joints], dtype=int)

    # -- helpers ----------------------------------------------------------------------------------------
    @staticmethod
    def _gather(vec: np.ndarray, idx: list[slice]) -> np.ndarray:
        return np.concatenate([vec[s] for s in idx]) if idx else np.zeros(0)

    def _t_ns(self, data) -> int:
        return self._t0_ns + int(round(float(data.time) * 1e9))

    def _stamp(self, t_ns: int):
        from foxglove.messages import Timestamp

        return Timestamp(t_ns // 1_000_000_000, t_ns % 1_000_000_000)

    def _log_reset(self, reason: str) -> None:
        """Log the state in ``self._cur`` (full signature) as the state after ``self.n_steps`` steps."""
        t = float(self._cur[self._sl_time][0])
        self._ch_reset.log({
            "step": self.n_steps, "time": t, "reason": reason, "sig": self._full_sig,
            "state_b64": base64.b64encode(self._cur.astype("<f8").tobytes()).decode("ascii"),
        }, log_time=self._t0_ns + int(round(t * 1e9)))
        self.n_resets += 1

    def _log_tf(self, data, extra=None) -> None:
        from foxglove.messages import FrameTransform, FrameTransforms, Quaternion, Vector3

        ts_ns = self._t_ns(data)
        stamp = self._stamp(ts_ns)
        tfs = []
        xpos = data.xpos.tolist()
        xyzw = mj_quat_to_xyzw(data.xquat).tolist()
        for i in range(1, self.model.nbody):
            p, (x, y, z, w) = xpos[i], xyzw[i]
            tfs.append(FrameTransform(timestamp=stamp, parent_frame_id="world", child_frame_id=self._body_names[i],
                                      translation=Vector3(x=p[0], y=p[1], z=p[2]),
                                      rotation=Quaternion(x=x, y=y, z=z, w=w)))
        q = np.empty(4)
        for i, frame_name in enumerate(self._cam_frames):
            R = data.cam_xmat[i].reshape(3, 3) @ np.diag([1.0, -1.0, -1.0])
            tfs.append(self._tf_from_matrix(stamp, frame_name, R, data.cam_xpos[i], q))
        if extra is not None:
            tfs.append(self._tf_from_matrix(stamp, extra[0], extra[1][:3, :3], extra[1][:3, 3], q))
        self._ch_tf.log(FrameTransforms(transforms=tfs), log_time=ts_ns)

    def _tf_from_matrix(self, stamp, child: str, R, p, q):
        from foxglove.messages import FrameTransform, Quaternion, Vector3

        _mj().mju_mat2Quat(q, np.ascontiguousarray(R, dtype=float).ravel())
        x, y, z, w = mj_quat_to_xyzw(q).tolist()
        return FrameTransform(timestamp=stamp, parent_frame_id="world", child_frame_id=child,
                              translation=Vector3(x=float(p[0]), y=float(p[1]), z=float(p[2])),
                              rotation=Quaternion(x=x, y=y, z=z, w=w))

    def _log_joints(self, data) -> None:
        self._ch_joints.log({
            "time": float(data.time), "names": self._joint_names,
            "positions": data.qpos[self._joint_qadr].tolist(),
            "velocities": data.qvel[self._joint_vadr].tolist(),
        }, log_time=self._t_ns(data))

    def _sync_state(self, data, reason: str) -> None:
        """Log a reset if the state of ``data`` differs from the last one logged (exact comparison)."""
        mj = _mj()
        mj.mj_getState(self.model, data, self._tmp_cont, self._cont_sig)
        if not np.array_equal(self._tmp_cont, self._gather(self._prev, self._cont_idx)):
            mj.mj_getState(self.model, data, self._cur, self._full_sig)
            self._prev[:] = self._cur
            self._inputs_prev_b = self._cur[self._input_ix].tobytes()
            self._log_reset(reason)

    # -- the recorder API -------------------------------------------------------------------------------
    def step(self, data) -> None:
        """Call after every ``mj_step``: logs the controls used (and the state, every ``state_every`` steps)."""
        if self._closed:
            return
        if self._file.error is not None:  # a write failed: stop now with the error, not at the next flush
            self._flush()
        mj = _mj()
        cur, prev = self._cur, self._prev
        mj.mj_getState(self.model, data, cur, self._full_sig)
        self.n_steps += 1
        n = self.n_steps
        t = float(cur[0])  # mjSTATE_TIME comes first
        flags = 0
        parts = [b"", cur[self._sl_ctrl].tobytes()]
        if n % self.state_every == 0:
            flags |= FLAG_STATE
            parts.append(cur[self._step_ix].tobytes())
        if self._input_ix.size:
            inputs = cur[self._input_ix].tobytes()
            if inputs != self._inputs_prev_b:
                flags |= FLAG_INPUTS
                parts.append(inputs)
                self._inputs_prev_b = inputs
        parts[0] = STEP_HEADER.pack(n, t, flags)
        t_ns = self._t0_ns + int(round(t * 1e9))
        self._ch_step.log(b"".join(parts), log_time=t_ns)
        # Something other than mj_step changed the state before this step (e.g. a teleport without
        # state_reset): keep the log replayable by storing the state after this step.
        jump = t != float(prev[0]) + self._dt
        if not jump and self._check_continuity and self.model.nv:
            v = self._vtmp
            mj.mj_differentiatePos(self.model, v, self._dt, prev[self._sl_qpos], cur[self._sl_qpos])
            np.subtract(v, cur[self._sl_qvel], out=v)
            np.abs(v, out=v)
            jump = float(v.max()) > 1e-6
        if jump:
            self.n_auto_resets += 1
            self._log_reset("auto: untracked state change before this step")
        prev[:] = cur
        if n % self._tf_every == 0:
            self._log_tf(data)
            self._log_joints(data)
        if n % self._flush_every == 0:
            self._flush()

    def state_reset(self, data) -> None:
        """Call after writing the state directly (teleport, park, reset): logs the full state for replay."""
        if self._closed:
            return
        mj = _mj()
        mj.mj_getState(self.model, data, self._cur, self._full_sig)
        self._prev[:] = self._cur
        self._inputs_prev_b = self._cur[self._input_ix].tobytes()
        self._log_reset("state_reset")
        self._log_tf(data)
        self._log_joints(data)

    def frame(self, frame, data) -> None:
        """Log an observation (``scenes.camera.RgbdFrame``) rendered from ``data``."""
        from foxglove.messages import CameraCalibration, RawImage

        if self._closed:
            return
        self._sync_state(data, "sync: state changed outside mj_step (found at a frame)")
        t_ns = self._t_ns(data)
        stamp = self._stamp(t_ns)
        fid = f"{self.camera}_optical"
        rgb = np.ascontiguousarray(frame.rgb, dtype=np.uint8)
        depth = np.ascontiguousarray(frame.depth, dtype="<f4")
        h, w = depth.shape
        self._ch_rgb.log(RawImage(timestamp=stamp, frame_id=fid, width=w, height=h, encoding="rgb8", step=3 * w,
                                  data=rgb.tobytes()), log_time=t_ns)
        self._ch_depth.log(RawImage(timestamp=stamp, frame_id=fid, width=w, height=h, encoding="32FC1", step=4 * w,
                                    data=depth.tobytes()), log_time=t_ns)
        K = np.asarray(frame.K, dtype=float)
        P = np.hstack([K, np.zeros((3, 1))])
        self._ch_calib.log(CameraCalibration(timestamp=stamp, frame_id=fid, width=w, height=h,
                                             distortion_model="plumb_bob", D=[0.0] * 5,
                                             K=[float(v) for v in K.ravel()], R=[1.0, 0, 0, 0, 1.0, 0, 0, 0, 1.0],
                                             P=[float(v) for v in P.ravel()]), log_time=t_ns)
        self._log_tf(data, extra=(fid, np.asarray(frame.T_world_cam, dtype=float)))
        self._last_frame, self._last_frame_ts = frame, t_ns
        self.n_frames += 1
        self._flush()  # what came before this observation survives a crash

    def maps(self, quality, angle, width) -> None:
        """Log the network's quality / angle [rad] / width [px] maps (float32 HxW) of the last frame."""
        from foxglove.messages import RawImage

        if self._closed:
            return
        t_ns = self._last_frame_ts if self._last_frame_ts is not None else self._t_ns(self.data)
        stamp = self._stamp(t_ns)
        for key, arr in (("quality", quality), ("angle", angle), ("width", width)):
            a = np.ascontiguousarray(arr, dtype="<f4")
            if a.ndim != 2:
                raise LogError(f"map {key!r} must be 2-D (H x W), got shape {a.shape}")
            h, w = a.shape
            self._ch_maps[key].log(RawImage(timestamp=stamp, frame_id=f"{self.camera}_optical", width=w, height=h,
                                            encoding="32FC1", step=4 * w, data=a.tobytes()), log_time=t_ns)

    def candidates(self, grasps) -> None:
        """Log grasp candidates (``GraspPose``, best first) as rotated rectangles + labels on the image."""
        from foxglove.messages import (
            Color,
            ImageAnnotations,
            Point2,
            PointsAnnotation,
            PointsAnnotationType,
            TextAnnotation,
        )

        if self._closed:
            return
        t_ns = self._last_frame_ts if self._last_frame_ts is not None else self._t_ns(self.data)
        stamp = self._stamp(t_ns)
        points, texts = [], []
        for rank, g in enumerate(grasps):
            box = self._image_box(g)
            if box is None:
                continue
            u, v, angle, width_px = box
            corners = _grasp_rectangle(u, v, angle, width_px, max(width_px / 2.0, 6.0))
            best = rank == 0
            color = Color(r=0.1, g=0.9, b=0.2, a=1.0) if best else Color(r=1.0, g=0.8, b=0.1, a=0.8)
            points.append(PointsAnnotation(timestamp=stamp, type=PointsAnnotationType.LineLoop,
                                           points=[Point2(x=float(a), y=float(b)) for a, b in corners],
                                           outline_color=color, thickness=2.0 if best else 1.0))
            texts.append(TextAnnotation(timestamp=stamp, position=Point2(x=float(u) + 4, y=float(v) - 4),
                                        text=f"#{rank} q={float(g.quality):.2f}", font_size=10.0, text_color=color,
                                        background_color=Color(r=0, g=0, b=0, a=0.5)))
        self._ch_cands.log(ImageAnnotations(points=points, texts=texts), log_time=t_ns)

    def _image_box(self, g):
        img = getattr(g, "image", None) or {}
        if all(k in img for k in ("u", "v", "angle", "width_px")):
            return float(img["u"]), float(img["v"]), float(img["angle"]), float(img["width_px"])
        f = self._last_frame
        if f is None:
            return None
        from scenes.camera import project, world_yaw_to_image_angle

        T = np.asarray(f.T_world_cam, dtype=float)
        p = np.asarray(g.position, dtype=float)
        (u, v), = project(p[None], f.K, T)
        depth = float((np.linalg.inv(T) @ np.append(p, 1.0))[2])
        if not (np.isfinite(u) and np.isfinite(v)) or depth <= 0:
            return None
        width_px = float(g.width_m) * float(f.K[0, 0]) / depth
        return float(u), float(v), world_yaw_to_image_angle(float(g.yaw), T), width_px

    def attempt(self, attempt) -> None:
        """Log one attempt's result on ``/events`` and its chosen grasp on ``/grasp/chosen``."""
        from foxglove.messages import Pose, PoseInFrame, Quaternion, Vector3

        if self._closed:
            return
        ev = dataclasses.asdict(attempt) if dataclasses.is_dataclass(attempt) else dict(attempt)
        ev["result"] = "success" if ev.get("success") else "failure"
        ev["time"] = float(self.data.time)
        ev["step"] = self.n_steps
        t_ns = self._t_ns(self.data)
        self._ch_events.log(json.loads(json.dumps(ev, default=_json_default)), log_time=t_ns)
        self.n_attempts += 1
        grasp = ev.get("grasp")
        if grasp and "position" in grasp:
            p = [float(x) for x in grasp["position"]]
            x, y, z, w = mj_quat_to_xyzw(top_down_quat(float(grasp.get("yaw", 0.0)))).tolist()
            self._ch_chosen.log(PoseInFrame(timestamp=self._stamp(t_ns), frame_id="world",
                                            pose=Pose(position=Vector3(x=p[0], y=p[1], z=p[2]),
                                                      orientation=Quaternion(x=x, y=y, z=z, w=w))), log_time=t_ns)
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
        self._ch_ended.log({"objects": ended, "step": self.n_steps}, log_time=self._t_ns(self.data))
        self._flush()

    # -- closing ----------------------------------------------------------------------------------------
    def close(self, reason: str = "closed") -> None:
        """Finish the file (idempotent). Safe to call from ``atexit`` or after an exception."""
        if self._closed:
            return
        self._closed = True
        _OPEN.discard(self)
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
            if self._old_sigterm is not None:
                try:
                    signal.signal(signal.SIGTERM, self._old_sigterm)
                except (ValueError, OSError):
                    pass
                self._old_sigterm = None
        if failed is not None and earlier is None:
            raise LogError(f"cannot finish log {self.path!r} (disk full or file too large?): "
                           f"{getattr(failed, 'strerror', None) or failed}")

    def __enter__(self) -> EpisodeRecorder:
        return self

    def __exit__(self, exc_type, exc, tb) -> None:
        self.close("closed" if exc_type is None else f"interrupted: {exc_type.__name__}")


def _sigterm_to_exit(signum, frame):  # pragma: no cover - exercised by process termination
    raise SystemExit(128 + signum)


def _json_default(o):
    if isinstance(o, np.ndarray):
        return o.tolist()
    if isinstance(o, np.generic):
        return o.item()
    return str(o)
