"""The HydroSpeed-v0 environments: single env, native vector env, tasks and rendering."""

from __future__ import annotations

from typing import Any

import gymnasium as gym

from hydro_gym.envs.hydro_speed import HydroSpeedEnv
from hydro_gym.envs.tasks import TaskConfig
from hydro_gym.envs.vector import HydroSpeedVectorEnv

__all__ = ["HydroSpeedEnv", "HydroSpeedVectorEnv", "TaskConfig", "make"]


def make(env_id: str = "HydroSpeed-v0", **kwargs: Any) -> gym.Env:
    """``gymnasium.make(env_id, **kwargs)`` with a ``TimeLimit`` of ``ceil(episode_seconds / dt)`` steps.

    The registered ``max_episode_steps`` (400) matches the default 2 s at 5 ms only; this helper
    keeps Gymnasium's ``TimeLimit`` in step with the env's own clock for any ``dt`` and
    ``episode_seconds``. An explicit ``max_episode_steps`` keyword wins.
    """
    env_kwargs = {k: v for k, v in kwargs.items() if k in TaskConfig.__dataclass_fields__}
    steps = kwargs.pop("max_episode_steps", None)
    if steps is None:
        steps = TaskConfig(**env_kwargs).n_steps
    return gym.make(env_id, max_episode_steps=steps, **kwargs)
