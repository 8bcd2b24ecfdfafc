"""The reader of episode logs (:func:`read_log`): tolerant of a truncated tail, strict about what is not a log."""

from __future__ import annotations

import base64
import io
import json
import os
import struct
from dataclasses import dataclass, field

import numpy as np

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

    def load_model(self):
        mj = _mj()
        if self.model_mjb is None:
            raise LogError(f"{self.path}: the log holds no {MODEL_ATTACHMENT} attachment (cannot rebuild)")
        return mj.MjModel.from_binary_path(MODEL_ATTACHMENT, {MODEL_ATTACHMENT: self.model_mjb})


def read_log(path) -> EpisodeLog:
    """Read an episode log, tolerating a truncated tail (``EpisodeLog.truncated`` says why it stopped)."""
    from mcap.exceptions import McapError
    from mcap.records import Attachment, Channel, Footer, Message, Metadata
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
    truncated = None
    footer = False
    n_in = n_state = nu = None
    try:
        for rec in StreamReader(io.BytesIO(raw), skip_magic=False).records:
            if isinstance(rec, Message):
                topic = channels.get(rec.channel_id)
                topics[topic] = topics.get(topic, 0) + 1
                if topic == STEP_TOPIC:
                    steps.append(_decode_step(rec.data, nu, n_state, n_in))
                elif topic == RESET_TOPIC:
                    d = json.loads(rec.data)
                    resets.append(ResetRecord(int(d["step"]), float(d["time"]), str(d["reason"]),
                                              np.frombuffer(base64.b64decode(d["state_b64"]), dtype="<f8").copy()))
                elif topic == "/events":
                    events.append(json.loads(rec.data))
            elif isinstance(rec, Channel):
                channels[rec.id] = rec.topic
                if rec.topic == STEP_TOPIC:
                    nu, n_state = int(rec.metadata["nu"]), int(rec.metadata["n_state"])
                    n_in = int(rec.metadata["n_input"])
            elif isinstance(rec, Metadata):
                if rec.name == "episode":
                    meta = dict(rec.metadata)
                elif rec.name == "replay":
                    replay = dict(rec.metadata)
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
    return EpisodeLog(path, meta, replay, mjb, init, steps, resets, events, end, topics, truncated)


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
