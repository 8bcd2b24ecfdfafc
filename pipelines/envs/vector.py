"""Several environments stepping in parallel worker processes (``gymnasium.vector.AsyncVectorEnv``)."""

from __future__ import annotations

import functools

from pipelines.envs.errors import EnvError


def make_vector_env(num_envs: int, context: str = "spawn", autoreset_mode: str = "NextStep", **env_kwargs):
    """``num_envs`` :class:`~pipelines.envs.PickEnv` (``env_kwargs``: its options) in an ``AsyncVectorEnv``, one
    process each. ``context`` is the processes' start method: ``spawn`` (the default) starts each from a fresh
    interpreter, so no renderer or thread of this process is inherited (``fork`` hangs in the worker's first
    reset once this process has rendered with EGL); ``autoreset_mode``: Gymnasium's
    (``NextStep``, ``SameStep`` or ``Disabled``)."""
    from gymnasium.vector import AsyncVectorEnv, AutoresetMode

    from pipelines.envs.pick_env import PickEnv

    if isinstance(num_envs, bool) or not isinstance(num_envs, int) or num_envs < 1:
        raise EnvError(f"num_envs must be an integer >= 1, got {num_envs!r}")
    modes = [m.value for m in AutoresetMode]
    if autoreset_mode not in modes:
        raise EnvError(f"unknown autoreset_mode {autoreset_mode!r}; valid: {', '.join(modes)}")
    PickEnv(**env_kwargs).close()  # the options are checked here, in this process, before any worker starts
    return AsyncVectorEnv([functools.partial(PickEnv, **env_kwargs) for _ in range(num_envs)], context=context,
                          autoreset_mode=AutoresetMode(autoreset_mode))
