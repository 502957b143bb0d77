"""Observation layout and scales of HydroSpeed-v0, shared by the envs and by every controller.

Controllers that work in physical units (the PID baselines) decode the observation with
:func:`decode`, so they read exactly what a learning agent reads and nothing more.
"""

from __future__ import annotations

import math
from collections.abc import Mapping

import numpy as np
import numpy.typing as npt

from hydro_gym.dynamics import STATE_NAMES, State

__all__ = [
    "Obs",
    "OBS_NAMES",
    "OBS_SIZE",
    "OBS_BOUND",
    "SPEED_SCALE",
    "ANGLE_SCALE",
    "SWASH_SPEED_SCALE",
    "PRESSURE_SCALE",
    "CURRENT_SCALE",
    "INTEGRAL_SCALE",
    "decode",
    "STATE_SIGNALS",
    "observed_state",
]


class Obs:
    """Indices of the observation vector."""

    ERROR = 0  # (reference - motor speed) / SPEED_SCALE
    REFERENCE = 1  # reference speed / SPEED_SCALE
    MOTOR_SPEED = 2  # motor speed / SPEED_SCALE
    SWASH_ANGLE = 3  # swashplate angle / ANGLE_SCALE
    SWASH_SPEED = 4  # swashplate speed / SWASH_SPEED_SCALE
    PRESSURE = 5  # pump pressure / PRESSURE_SCALE
    CURRENT = 6  # armature current / CURRENT_SCALE
    ERROR_INTEGRAL = 7  # integral of the speed error over time / INTEGRAL_SCALE
    PREV_ACTION = 8  # previous normalised action in [-1, 1]


OBS_NAMES = (
    "error",
    "reference",
    "motor_speed",
    "swash_angle",
    "swash_speed",
    "pressure",
    "current",
    "error_integral",
    "prev_action",
)
OBS_SIZE = 9
#: Every entry is clipped to [-OBS_BOUND, OBS_BOUND], so the space has finite bounds.
OBS_BOUND = 10.0

SPEED_SCALE = 120.0  # rad/s; the nominal no-load speed at full stroke is 110 rad/s
ANGLE_SCALE = math.radians(15.0)  # rad; the nominal stop
SWASH_SPEED_SCALE = 10.0  # rad/s
PRESSURE_SCALE = 5.0e6  # Pa; a 5 N m load needs about 5 MPa
CURRENT_SCALE = 3.0  # A; the default drive current limit
INTEGRAL_SCALE = 12.0  # rad; 0.1 s of a full-scale error


def decode(obs: npt.ArrayLike) -> dict[str, npt.NDArray[np.float64]]:
    """Physical values (SI) of an observation or a batch of observations (last axis = OBS_SIZE)."""
    o = np.asarray(obs, dtype=np.float64)
    if o.shape[-1] != OBS_SIZE:
        raise ValueError(f"observation must end in an axis of size {OBS_SIZE}, got shape {o.shape}")
    return {
        "error": o[..., Obs.ERROR] * SPEED_SCALE,
        "reference": o[..., Obs.REFERENCE] * SPEED_SCALE,
        "motor_speed": o[..., Obs.MOTOR_SPEED] * SPEED_SCALE,
        "swash_angle": o[..., Obs.SWASH_ANGLE] * ANGLE_SCALE,
        "swash_speed": o[..., Obs.SWASH_SPEED] * SWASH_SPEED_SCALE,
        "pressure": o[..., Obs.PRESSURE] * PRESSURE_SCALE,
        "current": o[..., Obs.CURRENT] * CURRENT_SCALE,
        "error_integral": o[..., Obs.ERROR_INTEGRAL] * INTEGRAL_SCALE,
        "prev_action": o[..., Obs.PREV_ACTION],
    }


#: The signals of :func:`decode` that are the plant's state, in :class:`hydro_gym.dynamics.State` order.
STATE_SIGNALS = STATE_NAMES
assert [getattr(State, k.upper()) for k in STATE_SIGNALS] == list(range(State.SIZE))


def observed_state(signals: Mapping[str, npt.ArrayLike]) -> npt.NDArray[np.float64]:
    """The plant state ``(n, State.SIZE)`` that decoded signals (:func:`decode`) hold; one observation: n = 1."""
    return np.stack([np.atleast_1d(np.asarray(signals[k], dtype=np.float64)) for k in STATE_SIGNALS], axis=-1)
