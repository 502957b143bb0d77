"""The reward of HydroSpeed-v0 and its bound: pure functions over arrays or floats."""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

import numpy as np

from hydro_gym.envs.spec import SPEED_SCALE

if TYPE_CHECKING:
    from hydro_gym.envs.config import TaskConfig

__all__ = ["reward", "reward_bound", "SCALAR_OPS", "NUMPY_OPS"]


def reward_bound(w_error: float, w_overshoot: float, w_action: float, w_action_change: float) -> float:
    """Largest per-step penalty: 2 w_err + 2 w_over + w_u + 4 w_du."""
    return 2.0 * w_error + 2.0 * w_overshoot + w_action + 4.0 * w_action_change


class _ScalarOps:
    """Python-float stand-ins for the NumPy ufuncs used by :func:`reward` (a batch of one).

    For one plant, a NumPy call costs about 0.4 us against 0.03 us for float arithmetic, so the
    single env evaluates the same formula on floats; IEEE arithmetic in the same order gives the
    same bits (``tests/test_vector_env.py`` checks single env against vector env exactly).
    """

    minimum = staticmethod(min)
    maximum = staticmethod(max)
    absolute = staticmethod(abs)


SCALAR_OPS: Any = _ScalarOps
NUMPY_OPS: Any = np


def reward(error: Any, direction: Any, action: Any, prev_action: Any, cfg: TaskConfig, ops: Any = NUMPY_OPS) -> Any:
    """Reward r = -(w_err min(|e|/S, 2) + w_over min(max(0, -d e)/S, 2) + w_u a^2 + w_du (a - a_prev)^2).

    ``e`` is the speed error [rad/s] against the reference held over the step, ``d`` in
    {-1, 0, 1} the direction of travel (sign of the last reference change, or of reference minus
    speed at the start of the episode), so ``-d e > 0`` is overshoot: speed beyond the reference.
    ``S`` is ``SPEED_SCALE``; actions are the clipped normalised actions in [-1, 1]. Arrays
    (``ops=NUMPY_OPS``) or floats (``ops=SCALAR_OPS``).
    """
    cap = 2.0 * SPEED_SCALE
    # min(max(-d e, 0), cap) = -max(min(d e, 0), -cap): overshoot is d e < 0
    over = ops.maximum(ops.minimum(direction * error, 0.0), -cap)
    du = action - prev_action
    return (
        (-cfg.w_error / SPEED_SCALE) * ops.minimum(ops.absolute(error), cap)
        + (cfg.w_overshoot / SPEED_SCALE) * over
        - cfg.w_action * (action * action)
        - cfg.w_action_change * (du * du)
    )
