"""The fuzzing library's user error."""

from pipelines.errors import PipelineError


class FuzzError(PipelineError):
    """A bad fuzzing request (unknown kind, non-positive case count, unwritable output...)."""
