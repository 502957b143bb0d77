"""hydro_gym: the Humaidi-Olewi (2009) hydraulic speed drive as a Gymnasium benchmark.

``import hydro_gym`` registers ``HydroSpeed-v0`` with Gymnasium.
"""

from __future__ import annotations

from hydro_gym.dynamics import STATE_NAMES, Input, State, derivatives, integrate
from hydro_gym.params import PlantParams
from hydro_gym.simulate import simulate

__version__ = "0.1.0"

__all__ = ["PlantParams", "State", "Input", "STATE_NAMES", "derivatives", "integrate", "simulate", "__version__"]

from hydro_gym import _registration  # noqa: E402,F401  (registers the env ids)
from hydro_gym.envs import make  # noqa: E402  (gymnasium.make with a TimeLimit matching episode_seconds / dt)

__all__ += ["make"]
