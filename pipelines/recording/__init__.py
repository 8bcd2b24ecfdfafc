"""Episode recording: the MCAP writer, reader and file schema, and replay (verify, video, summary).

One round, one file, in Foxglove schemas, with enough in it for bit-exact re-simulation (``docs/logs.md``).
"""

from pipelines.recording.errors import LogError
from pipelines.recording.reader import EpisodeLog, ResetRecord, StepRecord, read_log
from pipelines.recording.replay import (
    DEFAULT_CAMERA,
    ReplayResult,
    VerifyResult,
    render_video,
    summary_lines,
    verify,
)
from pipelines.recording.schema import FORMAT, FORMAT_VERSION, mj_quat_to_xyzw
from pipelines.recording.writer import EpisodeRecorder, package_versions, round_metadata

__all__ = ["DEFAULT_CAMERA", "FORMAT", "FORMAT_VERSION", "EpisodeLog", "EpisodeRecorder", "LogError",
           "ReplayResult", "ResetRecord", "StepRecord", "VerifyResult", "mj_quat_to_xyzw", "package_versions",
           "read_log", "render_video", "round_metadata", "summary_lines", "verify"]
