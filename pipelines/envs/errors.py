"""The error type of ``pipelines.envs``."""

from pipelines.errors import PipelineError


class EnvError(PipelineError):
    """A user mistake with the Gymnasium environments (options, actions, calling order, policies)."""
