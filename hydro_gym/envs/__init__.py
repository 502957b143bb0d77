"""The HydroSpeed-v0 environments: single env, native vector env, and their parts.

``config`` (keywords and defaults), ``episodes`` (draws), ``reward``, ``spec`` (observation
layout), ``core`` (the batched episode state both envs step), ``render``.
"""

from __future__ import annotations

from typing import Any

import gymnasium as gym

from hydro_gym.envs.config import TaskConfig
from hydro_gym.envs.hydro_speed import HydroSpeedEnv
from hydro_gym.envs.vector import HydroSpeedVectorEnv

__all__ = ["HydroSpeedEnv", "HydroSpeedVectorEnv", "TaskConfig", "make"]


def make(env_id: str = "HydroSpeed-v0", **kwargs: Any) -> gym.Env:
    """``gymnasium.make(env_id, **kwargs)``: a plain alias (the env truncates on its own clock)."""
    return gym.make(env_id, **kwargs)
