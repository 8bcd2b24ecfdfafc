"""The error type of ``pipelines.recording``."""

from pipelines.errors import PipelineError


class LogError(PipelineError):
    """A user mistake in episode logs (a missing, empty, corrupt or truncated-beyond-use MCAP file)."""
