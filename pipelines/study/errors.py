"""The error type of ``pipelines.study``."""

from pipelines.errors import PipelineError


class StudyError(PipelineError):
    """A user mistake in the comparison study, detection scoring and benchmarks."""
