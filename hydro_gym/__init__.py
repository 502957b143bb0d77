"""hydro_gym: the Humaidi-Olewi (2009) hydraulic speed drive as a Gymnasium benchmark.

``import hydro_gym`` registers ``HydroSpeed-v0``, ``HydroSpeed-v1`` and ``HydroSpeedReal-v0`` with Gymnasium.
"""

from __future__ import annotations

from hydro_gym import _registration  # noqa: F401  (registers the env ids)
from hydro_gym.conditions import Conditions
from hydro_gym.dynamics import STATE_NAMES, Input, State, derivatives, integrate, linearize
from hydro_gym.envs import TaskConfig, make
from hydro_gym.params import PlantParams
from hydro_gym.simulate import simulate

__version__ = "0.9.3"

__all__ = [
    "PlantParams",
    "TaskConfig",
    "Conditions",
    "State",
    "Input",
    "STATE_NAMES",
    "derivatives",
    "integrate",
    "linearize",
    "simulate",
    "make",
    "__version__",
]
