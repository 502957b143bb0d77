"""The reward of HydroSpeed-v0/v1 and its bound: pure functions over arrays or floats.

v1 adds two terms to v0's formula, both zero-weighted in v0 (so v0's rewards are bit for bit
what they were): a precision term that stays steep near zero error, and an L1 action-rate term.
A third, zero-weighted in v0 and v1 (an env keyword, ``w_peak_overshoot``), pays the growth of the peak
overshoot as a fraction of the step (:func:`peak_growth`): summed over a step response it is the
peak overshoot metric itself, ``hydro_gym.metrics.overshoot_pct`` / 100.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

import numpy as np

from hydro_gym.envs.spec import SPEED_SCALE

if TYPE_CHECKING:
    from hydro_gym.envs.config import TaskConfig

__all__ = ["reward", "reward_bound", "peak_growth", "PEAK_STEP_FLOOR", "PEAK_CAP", "SCALAR_OPS", "NUMPY_OPS"]

#: The smallest step [rad/s] the peak-overshoot term divides by: a settled start or a load pulse can
#: leave the set value within a few rad/s of the speed, where a fraction of the step means nothing.
PEAK_STEP_FLOOR = 10.0

#: The largest peak-overshoot fraction the term counts (so one step's penalty is at most ``2 w``).
PEAK_CAP = 2.0


def reward_bound(
    w_error: float,
    w_overshoot: float,
    w_action: float,
    w_action_change: float,
    w_precision: float = 0.0,
    w_action_rate: float = 0.0,
    w_peak_overshoot: float = 0.0,
) -> float:
    """Largest per-step penalty: 2 w_err + 2 w_over + w_u + 4 w_du + w_prec + 2 w_rate + PEAK_CAP w_peak."""
    bound = 2.0 * w_error + 2.0 * w_overshoot + w_action + 4.0 * w_action_change + w_precision + 2.0 * w_action_rate
    return bound + PEAK_CAP * w_peak_overshoot if w_peak_overshoot else bound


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


def peak_growth(error: Any, direction: Any, peak: Any, step: Any, ops: Any = NUMPY_OPS) -> tuple[Any, Any]:
    """How much the peak overshoot grew this step, and the new peak, both as fractions of the step.

    ``f = min(max(0, -d e) / A, PEAK_CAP)`` is this step's overshoot as a fraction of the step ``A`` (the
    distance from the speed to the set value when the set value was last set, at least
    ``PEAK_STEP_FLOOR``); the peak is ``max(peak, f)`` and the growth ``max(peak, f) - peak``. The env
    subtracts ``w_peak_overshoot`` times the growth from the reward, so a step response pays
    ``w_peak_overshoot * peak / A`` in all, once, however long the speed stays beyond the set value (the
    plain overshoot term pays for every step there). Arrays or floats (``ops``), like :func:`reward`.
    """
    f = ops.minimum(ops.maximum(-(direction * error), 0.0) / step, PEAK_CAP)
    new = ops.maximum(peak, f)
    return new - peak, new


def reward(error: Any, direction: Any, action: Any, prev_action: Any, cfg: TaskConfig, ops: Any = NUMPY_OPS) -> Any:
    """The reward of one step (arrays or floats), v0's terms and v1's.

    ``r = -(w_err min(|e|/S, 2) + w_over min(max(0, -d e)/S, 2) + w_u a^2 + w_du (a - a_prev)^2
    + w_prec |e| / (|e| + e_p) + w_rate |a - a_prev|)``.

    ``e`` is the speed error [rad/s] against the reference held over the step, ``d`` in
    {-1, 0, 1} the direction of travel (sign of the last reference change, or of reference minus
    speed at the start of the episode), so ``-d e > 0`` is overshoot: speed beyond the reference.
    ``S`` is ``SPEED_SCALE``; actions are the clipped normalised actions in [-1, 1]. Arrays
    (``ops=NUMPY_OPS``) or floats (``ops=SCALAR_OPS``).

    The last two terms are HydroSpeed-v1's (weights 0 in v0, where they are not evaluated at all):
    ``|e| / (|e| + e_p)`` (``e_p = precision_scale``, 1 rad/s in v1) has slope ``1/e_p`` at zero,
    120x that of ``|e|/S``, so the last rad/s before the set value pays; it saturates at 1 (half
    way at ``e_p``) and keeps a gradient ``e_p / e^2`` far out. It is a ratio, not an exponential,
    so the float path and the NumPy path round alike (``exp`` differs in the last bit between
    libm and NumPy). ``|a - a_prev|`` (L1, not squared) makes a dither of amplitude ``d`` cost
    ``d`` per step while one sparse pulse costs once, so a breakaway pulse is cheap and noise is not.
    """
    cap = 2.0 * SPEED_SCALE
    # min(max(-d e, 0), cap) = -max(min(d e, 0), -cap): overshoot is d e < 0
    over = ops.maximum(ops.minimum(direction * error, 0.0), -cap)
    du = action - prev_action
    r = (
        (-cfg.w_error / SPEED_SCALE) * ops.minimum(ops.absolute(error), cap)
        + (cfg.w_overshoot / SPEED_SCALE) * over
        - cfg.w_action * (action * action)
        - cfg.w_action_change * (du * du)
    )
    if cfg.w_precision:
        ae = ops.absolute(error)
        r = r - cfg.w_precision * (ae / (ae + cfg.precision_scale))
    if cfg.w_action_rate:
        r = r - cfg.w_action_rate * ops.absolute(du)
    return r
