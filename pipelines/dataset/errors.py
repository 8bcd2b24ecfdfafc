"""The error type of ``pipelines.dataset``."""

from pipelines.errors import PipelineError


class DatasetError(PipelineError):
    """A user mistake in dataset generation (bad options, a corrupt index, another configuration's folder)."""
