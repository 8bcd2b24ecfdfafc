"""The error type of ``pipelines.batch``."""

from pipelines.errors import PipelineError


class BatchError(PipelineError):
    """A user mistake in batch evaluation (bad options, an episodes file of another configuration)."""
