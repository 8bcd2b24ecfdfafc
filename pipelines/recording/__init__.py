"""Episode recording: the MCAP writer, reader and file schema, and replay (verify, summary, videos and stills).

One round, one file, in Foxglove schemas, with enough in it for bit-exact re-simulation (``docs/logs.md``).
"""

from pipelines.recording.errors import LogError
from pipelines.recording.overlay import AttemptSpan, attempt_spans
from pipelines.recording.reader import (
    Calibration,
    CandidateBox,
    CandidateSet,
    EpisodeLog,
    MapRecord,
    PoseRecord,
    ResetRecord,
    StepRecord,
    read_log,
)
from pipelines.recording.replay import DEFAULT_CAMERA, ReplayResult, VerifyResult, summary_lines, verify
from pipelines.recording.schema import FORMAT, FORMAT_VERSION, mj_quat_to_xyzw
from pipelines.recording.video import render_still, render_video, still_time, write_png
from pipelines.recording.views import VIRTUAL_CAMERAS, FreeView, camera_choices, parse_view
from pipelines.recording.writer import EpisodeRecorder, package_versions, round_metadata

__all__ = ["DEFAULT_CAMERA", "FORMAT", "FORMAT_VERSION", "VIRTUAL_CAMERAS", "AttemptSpan", "Calibration",
           "CandidateBox", "CandidateSet", "EpisodeLog", "EpisodeRecorder", "FreeView", "LogError", "MapRecord",
           "PoseRecord", "ReplayResult", "ResetRecord", "StepRecord", "VerifyResult", "attempt_spans",
           "camera_choices", "mj_quat_to_xyzw", "package_versions", "parse_view", "read_log", "render_still",
           "render_video", "round_metadata", "still_time", "summary_lines", "verify", "write_png"]
