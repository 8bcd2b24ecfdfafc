"""The error type of ``pipelines.picking``."""

from pipelines.errors import PipelineError


class PickingError(PipelineError):
    """A user mistake in the closed loop (scene/round options, planners, grasp trials)."""
