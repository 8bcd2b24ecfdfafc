"""The reader of episode logs (:func:`read_log`): tolerant of a truncated tail, strict about what is not a log.

Besides what replay needs (steps, resets, events), it keeps what the video overlays draw: the grasp candidates
(``/grasps/candidates``), the quality maps (``/ranet/quality``), the camera calibration and the chosen poses
(``/grasp/chosen``). Logs without those topics (older ones, planners without maps) read with empty lists.
"""

from __future__ import annotations

import base64
import io
import json
import os
import re
import struct
import zlib
from dataclasses import dataclass, field

import numpy as np

from pipelines.common.capture import captured_stderr
from pipelines.recording.errors import LogError
from pipelines.recording.schema import (
    FLAG_INPUTS,
    FLAG_STATE,
    FORMAT,
    INITIAL_STATE_ATTACHMENT,
    MODEL_ATTACHMENT,
    RESET_TOPIC,
    STEP_HEADER,
    STEP_TOPIC,
    _mj,
)


@dataclass
class StepRecord:
    step: int
    time: float
    ctrl: np.ndarray
    state: np.ndarray | None = None
    inputs: np.ndarray | None = None


@dataclass
class ResetRecord:
    step: int
    time: float
    reason: str
    state: np.ndarray  # full (mjSTATE_INTEGRATION) state

    @property
    def auto(self) -> bool:
        return self.reason.startswith("auto")


@dataclass
class CandidateBox:
    """One grasp candidate of ``/grasps/candidates``: its rectangle in the logged image [px] and its label."""

    rank: int
    corners: np.ndarray  # (4, 2) (u, v) in the pixels of the logged /camera/rgb image
    label: str = ""
    quality: float | None = None


@dataclass
class CandidateSet:
    """The candidates of one plan (best first)."""

    time: float  # [s] sim time of the observation they were planned on
    seq: int  # position of the message in the file (orders it against /events)
    boxes: list[CandidateBox] = field(default_factory=list)


@dataclass
class MapRecord:
    time: float  # [s] sim time
    seq: int
    data: np.ndarray  # float32 H x W


@dataclass
class Calibration:
    K: np.ndarray  # 3 x 3 [px]
    width: int
    height: int
    frame_id: str  # e.g. "overhead_optical"

    @property
    def camera(self) -> str:
        """The name of the MuJoCo camera the images come from."""
        return self.frame_id[:-len("_optical")] if self.frame_id.endswith("_optical") else self.frame_id


@dataclass
class PoseRecord:
    time: float  # [s] sim time
    position: np.ndarray  # (3,) [m] in the world
    orientation_xyzw: np.ndarray  # (4,) Foxglove order


@dataclass
class EpisodeLog:
    """What :func:`read_log` recovers from one file."""

    path: str
    metadata: dict
    replay: dict
    model_mjb: bytes | None
    initial_state: np.ndarray | None
    steps: list[StepRecord] = field(default_factory=list)
    resets: list[ResetRecord] = field(default_factory=list)
    events: list[dict] = field(default_factory=list)
    end: dict | None = None
    topics: dict = field(default_factory=dict)  # topic -> message count
    truncated: str | None = None  # why reading stopped early, None for a complete file
    event_seq: list[int] = field(default_factory=list)  # position in the file of each event (see CandidateSet.seq)
    candidates: list[CandidateSet] = field(default_factory=list)
    quality_maps: list[MapRecord] = field(default_factory=list)
    calibration: Calibration | None = None  # the last /camera/calibration
    chosen: list[PoseRecord] = field(default_factory=list)
    corrupt_attachments: tuple[str, ...] = ()  # attachments whose bytes do not match their CRC (not used)

    def load_model(self):
        mj = _mj()
        if MODEL_ATTACHMENT in self.corrupt_attachments:
            raise LogError(f"{self.path}: the {MODEL_ATTACHMENT} attachment is corrupt (its CRC does not match; "
                           "cannot rebuild)")
        if self.model_mjb is None:
            raise LogError(f"{self.path}: the log holds no {MODEL_ATTACHMENT} attachment (cannot rebuild)")
        with captured_stderr() as said:  # MuJoCo prints "WARNING: Invalid model: ..." before it fails
            try:
                model, err = mj.MjModel.from_binary_path(MODEL_ATTACHMENT, {MODEL_ATTACHMENT: self.model_mjb}), None
            except (ValueError, mj.FatalError) as exc:  # "failed to load from mjb", "Could not allocate memory"
                model, err = None, exc
        if err is not None:
            detail = "; ".join(x for x in (str(err), said.line()) if x)
            raise LogError(f"{self.path}: the {MODEL_ATTACHMENT} attachment is not a model MuJoCo "
                           f"{mj.__version__} can load ({detail})")
        said.release()
        return model


def read_log(path) -> EpisodeLog:
    """Read an episode log, tolerating a truncated tail (``EpisodeLog.truncated`` says why it stopped)."""
    from mcap.exceptions import McapError
    from mcap.records import Attachment, Channel, Footer, Message, Metadata, Schema
    from mcap.stream_reader import StreamReader

    path = os.fspath(path)
    if not os.path.isfile(path):
        raise LogError(f"log {path!r} does not exist")
    with open(path, "rb") as f:
        raw = f.read()
    if not raw:
        raise LogError(f"{path}: empty file, not an MCAP log")
    if not raw.startswith(b"\x89MCAP"):
        raise LogError(f"{path}: not an MCAP file")
    meta, replay, end = {}, {}, None
    mjb = init = None
    channels: dict[int, str] = {}
    topics: dict[str, int] = {}
    steps: list[StepRecord] = []
    resets: list[ResetRecord] = []
    events: list[dict] = []
    views = _ViewTopics()
    schemas: dict[int, Schema] = {}
    channel_schema: dict[int, int] = {}
    seq = 0
    t0_ns: int | None = None
    truncated = None
    footer = False
    n_in = n_state = nu = None
    try:
        for rec in StreamReader(io.BytesIO(raw), skip_magic=False).records:
            if isinstance(rec, Message):
                topic = channels.get(rec.channel_id)
                topics[topic] = topics.get(topic, 0) + 1
                seq += 1
                if topic == STEP_TOPIC:
                    steps.append(_decode_step(rec.data, nu, n_state, n_in))
                    if t0_ns is None:
                        t0_ns = rec.log_time - int(round(steps[-1].time * 1e9))
                elif topic == RESET_TOPIC:
                    d = json.loads(rec.data)
                    resets.append(ResetRecord(int(d["step"]), float(d["time"]), str(d["reason"]),
                                              np.frombuffer(base64.b64decode(d["state_b64"]), dtype="<f8").copy()))
                elif topic == "/events":
                    events.append(json.loads(rec.data))
                    views.event_seq.append(seq)
                elif topic in _VIEW_TOPICS:
                    views.add(topic, schemas.get(channel_schema.get(rec.channel_id)), rec.data, rec.log_time, seq)
            elif isinstance(rec, Schema):
                schemas[rec.id] = rec
            elif isinstance(rec, Channel):
                channels[rec.id] = rec.topic
                channel_schema[rec.id] = rec.schema_id
                if rec.topic == STEP_TOPIC:
                    nu, n_state = int(rec.metadata["nu"]), int(rec.metadata["n_state"])
                    n_in = int(rec.metadata["n_input"])
            elif isinstance(rec, Metadata):
                if rec.name == "episode":
                    meta = dict(rec.metadata)
                elif rec.name == "replay":
                    replay = dict(rec.metadata)
                    t0_ns = _int_or_none(replay.get("t0_ns"))
                elif rec.name == "episode_end":
                    end = dict(rec.metadata)
            elif isinstance(rec, Attachment):
                if rec.name == MODEL_ATTACHMENT:
                    mjb = bytes(rec.data)
                elif rec.name == INITIAL_STATE_ATTACHMENT:
                    init = np.frombuffer(rec.data, dtype="<f8").copy()
            elif isinstance(rec, Footer):
                footer = True
    except (McapError, struct.error, ValueError, KeyError, EOFError, json.JSONDecodeError) as exc:
        truncated = f"{type(exc).__name__}: {exc}" if str(exc) else type(exc).__name__
    except Exception as exc:  # zstd errors of a cut chunk have library-specific types
        truncated = f"{type(exc).__name__}: {exc}"
    if truncated is None and not footer:
        truncated = "no footer"
    if not replay or replay.get("format") != FORMAT:
        raise LogError(f"{path}: an MCAP file, but not a ranet-grasp episode log (no '{FORMAT}' replay metadata)")
    meta = {k: _maybe_json(v) for k, v in meta.items()}
    corrupt = _corrupt_attachments(raw)
    if INITIAL_STATE_ATTACHMENT in corrupt:
        init = None
    log = EpisodeLog(path, meta, replay, mjb, init, steps, resets, events, end, topics, truncated,
                     corrupt_attachments=tuple(sorted(corrupt)))
    views.finish(log, t0_ns or 0)
    return log


_ATTACHMENT_OP = 0x09


def _corrupt_attachments(raw: bytes) -> set[str]:
    """Names of the attachments (top-level records: never in chunks) whose stored CRC-32 is not 0 and does not
    match their bytes. MuJoCo must never be handed a corrupt model: it may allocate without bound or abort."""
    bad: set[str] = set()
    off = 8  # after the magic
    while off + 9 <= len(raw):
        op = raw[off]
        (n,) = struct.unpack_from("<Q", raw, off + 1)
        if off + 9 + n > len(raw):
            break
        if op == _ATTACHMENT_OP and n >= 32:
            body = raw[off + 9:off + 9 + n]
            (stored,) = struct.unpack_from("<I", body, n - 4)
            if stored and zlib.crc32(body[:-4]) != stored:
                (k,) = struct.unpack_from("<I", body, 16)
                bad.add(body[20:20 + k].decode("utf-8", errors="replace"))
        off += 9 + n
    return bad


def _int_or_none(v) -> int | None:
    try:
        return int(v)
    except (TypeError, ValueError):
        return None


_VIEW_TOPICS = ("/grasps/candidates", "/ranet/quality", "/camera/calibration", "/grasp/chosen")
_LABEL = re.compile(r"#(\d+)(?:\s+q=([-+0-9.eE]+))?")


class _ViewTopics:
    """Decodes the protobuf messages the overlays need, with the classes built from the file's own schemas.

    A message that does not decode is skipped (the log still replays); without the protobuf package none is.
    """

    def __init__(self):
        self.event_seq: list[int] = []
        self._classes: dict[int, object] = {}
        self._raw: list[tuple[str, object, int, int]] = []  # topic, message, log_time, seq

    def _cls(self, schema):
        if schema is None or schema.encoding != "protobuf":
            return None
        if schema.id not in self._classes:
            try:
                from google.protobuf import descriptor_pb2, descriptor_pool, message_factory

                pool = descriptor_pool.DescriptorPool()
                for fd in descriptor_pb2.FileDescriptorSet.FromString(schema.data).file:
                    pool.Add(fd)
                self._classes[schema.id] = message_factory.GetMessageClass(pool.FindMessageTypeByName(schema.name))
            except Exception:  # no protobuf package, or a schema it cannot load: no overlays from this topic
                self._classes[schema.id] = None
        return self._classes[schema.id]

    def add(self, topic: str, schema, data: bytes, log_time: int, seq: int) -> None:
        cls = self._cls(schema)
        if cls is None:
            return
        try:
            self._raw.append((topic, cls.FromString(data), log_time, seq))
        except Exception:  # a message that does not decode is left out
            return

    def finish(self, log: EpisodeLog, t0_ns: int) -> None:
        log.event_seq = list(self.event_seq)
        for topic, msg, log_time, seq in self._raw:
            t = (log_time - t0_ns) / 1e9
            try:
                if topic == "/grasps/candidates":
                    log.candidates.append(CandidateSet(t, seq, _boxes(msg)))
                elif topic == "/ranet/quality" and msg.encoding == "32FC1":
                    a = np.frombuffer(msg.data, dtype="<f4")
                    a = a[: msg.height * msg.width] if msg.step == 4 * msg.width else a
                    log.quality_maps.append(MapRecord(t, seq, a.reshape(msg.height, msg.width).copy()))
                elif topic == "/camera/calibration" and len(msg.K) == 9:
                    log.calibration = Calibration(np.array(msg.K, dtype=float).reshape(3, 3), int(msg.width),
                                                  int(msg.height), str(msg.frame_id))
                elif topic == "/grasp/chosen":
                    p, o = msg.pose.position, msg.pose.orientation
                    log.chosen.append(PoseRecord(t, np.array([p.x, p.y, p.z]), np.array([o.x, o.y, o.z, o.w])))
            except (ValueError, AttributeError):  # a malformed message is left out
                continue


def _boxes(msg) -> list[CandidateBox]:
    out = []
    texts = list(msg.texts)
    for i, pa in enumerate(msg.points):
        pts = np.array([(q.x, q.y) for q in pa.points], dtype=float)
        if pts.shape != (4, 2):
            continue
        label = texts[i].text if len(texts) == len(msg.points) else ""
        m = _LABEL.search(label)
        rank = int(m.group(1)) if m else i
        quality = float(m.group(2)) if m and m.group(2) else None
        out.append(CandidateBox(rank, pts, label, quality))
    return out


def _maybe_json(v: str):
    try:
        return json.loads(v)
    except (json.JSONDecodeError, TypeError):
        return v


def _decode_step(buf: bytes, nu: int, n_state: int, n_in: int) -> StepRecord:
    k, t, flags = STEP_HEADER.unpack_from(buf, 0)
    arr = np.frombuffer(buf, dtype="<f8", offset=STEP_HEADER.size)
    ctrl, off = arr[:nu], nu
    state = inputs = None
    if flags & FLAG_STATE:
        state, off = arr[off:off + n_state], off + n_state
    if flags & FLAG_INPUTS:
        inputs, off = arr[off:off + n_in], off + n_in
    if off != arr.size:
        raise ValueError(f"/sim/step message {k} has {arr.size} values, expected {off}")
    return StepRecord(int(k), float(t), ctrl, state, inputs)
