"""LQI: a linear-quadratic regulator with integral action on ``hydro_gym.linearize``, scheduled on the set value.

For a grid of set values ``r`` (both signs), the plant is linearised at its operating point
(:func:`hydro_gym.equilibrium.operating_point`, nominal plant, no load; the swashplate taken as just
slipping, so the linear model is that of the moving plate, not of the stuck branch), discretised with a
zero-order hold at the env's period, and augmented with the integral of the speed error. The gain
``K = dlqr(Ad, Bd, Q, R)`` (python-control) weighs each state by Bryson's rule. At run time the nearest
grid point's gain and operating point give ``E = E*(r) - K [x - x*(r); z]``, clipped to the voltage
limit, with the integrator frozen while the output saturates and pushes further (conditional
anti-windup). It sees only the decoded observation, like the PIDs.

What it assumes: the nominal plant (no identification; the report's "scheduled on the identified
plant" variant is not built) and a smooth plant: Coulomb friction and the stick band of the swashplate
are outside any linearisation, which is what limits it here (``reports/benchmark.md``, ``lqi``).
"""

from __future__ import annotations

from typing import Any

import numpy as np
import numpy.typing as npt

from baselines.pid import PhysicalController, Signals
from hydro_gym.dynamics import Input, State, linearize
from hydro_gym.envs.config import TaskConfig
from hydro_gym.equilibrium import operating_point
from hydro_gym.params import PlantParams

__all__ = ["LQI", "lqi_gains", "lqi"]

FloatArray = npt.NDArray[np.float64]

#: Bryson's rule: the largest acceptable deviation of each state, the integral and the input.
#: Chosen on the design plants (``report.design_eval``, 20 + 10 plants): with 24 V / 2 rad/s / 0.02 rad / 0.2 rad
#: the loop limit-cycled on most randomised plants (ITAE 65); these weights are the most aggressive of four
#: tried that stayed stable over the box (ITAE 0.91, overshoot 13 %, with the 0.07 s prefilter).
BRYSON = {
    "current": 3.0,  # A
    "swash_speed": 10.0,  # rad/s
    "swash_angle": 0.1,  # rad
    "pressure": 5.0e6,  # Pa
    "motor_speed": 5.0,  # rad/s
    "integral": 0.5,  # rad (speed error integrated over time)
    "voltage": 3.0,  # V
}
_ORDER = ("current", "swash_speed", "swash_angle", "pressure", "motor_speed")
assert [getattr(State, n.upper()) for n in _ORDER] == list(range(State.SIZE))  # the state's own order


def lqi_gains(
    params: PlantParams, references: npt.ArrayLike, dt: float, bryson: dict[str, float] | None = None
) -> tuple[FloatArray, FloatArray, FloatArray]:
    """Gains ``K (n, 6)``, operating states ``x* (n, 5)`` and voltages ``E* (n,)`` for each set value."""
    import control
    from scipy.signal import cont2discrete

    b = {**BRYSON, **(bryson or {})}
    refs = np.atleast_1d(np.asarray(references, dtype=np.float64))
    xs, es = operating_point(params, refs, 0.0)
    # Bryson's rule as a change of units (x = S x^, u = s_u u^, Q^ = I, R^ = 1): the pressure is 1e6 times
    # the current in SI, which the Riccati solver does not survive unscaled
    sx = np.array([b[k] for k in (*_ORDER, "integral")])
    su = b["voltage"]
    gains = []
    for x, e, ref in zip(xs, es, refs, strict=True):
        xl = x.copy()
        xl[State.SWASH_SPEED] = 1e-2 * np.sign(ref or 1.0)  # the slipping branch, not the stuck one
        a, bm = linearize(xl, np.array([e, 0.0]), params)
        ad, bd, *_ = cont2discrete((a, bm[:, [Input.VOLTAGE]], np.eye(5), np.zeros((5, 1))), dt, method="zoh")
        # z_{k+1} = z_k + dt (r - w): the augmented state is [x - x*; z]
        aa = np.zeros((6, 6))
        aa[:5, :5] = ad
        aa[5, State.MOTOR_SPEED] = -dt
        aa[5, 5] = 1.0
        ba = np.vstack([bd, [[0.0]]])
        a_hat = aa * (sx[None, :] / sx[:, None])
        b_hat = ba * (su / sx[:, None])
        k_hat, _, _ = control.dlqr(a_hat, b_hat, np.eye(6), np.eye(1))
        gains.append(su * np.asarray(k_hat, dtype=np.float64).reshape(6) / sx)
    return np.array(gains), np.asarray(xs, dtype=np.float64), np.asarray(es, dtype=np.float64)


class LQI(PhysicalController):
    """The scheduled LQI (see the module docstring); batched over plants like the PIDs."""

    def __init__(
        self,
        params: PlantParams | None = None,
        *,
        dt: float | None = None,
        max_voltage: float | None = None,
        grid: npt.ArrayLike | None = None,
        bryson: dict[str, float] | None = None,
        reference_tf: float = 0.07,
    ) -> None:
        env = TaskConfig()
        self.params = PlantParams() if params is None else params
        self.dt = env.dt if dt is None else float(dt)
        self.max_voltage = env.max_voltage if max_voltage is None else float(max_voltage)
        # set values off the stop (the nominal plant reaches about 110 rad/s at full stroke)
        g = np.linspace(5.0, 95.0, 19) if grid is None else np.asarray(grid, dtype=np.float64)
        self.grid = np.concatenate([-g[::-1], g])
        self.k, self.x_op, self.e_op = lqi_gains(self.params, self.grid, self.dt, bryson)
        self._z: Any = 0.0
        # a first-order set-value prefilter (as the cascade PID's), started at the measured speed
        self._prefilter_gain = -np.expm1(-self.dt / reference_tf) if reference_tf > 0 else 1.0
        self._ref: Any = np.nan

    def reset(self, mask: npt.ArrayLike | None = None) -> None:
        """Zero the integrators (of the plants in ``mask``)."""
        if mask is None or np.ndim(self._z) == 0:
            self._z, self._ref = 0.0, np.nan
        else:
            m = np.asarray(mask, dtype=bool)
            z = np.array(np.broadcast_to(self._z, m.shape), dtype=np.float64)
            z[m] = 0.0
            ref = np.array(np.broadcast_to(self._ref, m.shape), dtype=np.float64)
            ref[m] = np.nan
            self._z, self._ref = z, ref

    def voltage(self, signals: Signals) -> FloatArray:
        """DC-motor voltage [V] from the set value and the measured state."""
        raw = np.atleast_1d(np.asarray(signals["reference"], dtype=np.float64))
        x = np.stack(
            [np.atleast_1d(np.asarray(signals[k], dtype=np.float64)) for k in _ORDER], axis=-1
        )  # (n, 5) in State order
        prev = np.broadcast_to(np.asarray(self._ref, dtype=np.float64), raw.shape)
        prev = np.where(np.isnan(prev), x[:, State.MOTOR_SPEED], prev)
        ref = prev + self._prefilter_gain * (raw - prev)
        self._ref = ref
        j = np.abs(self.grid[None, :] - ref[:, None]).argmin(axis=1)
        z = np.broadcast_to(np.asarray(self._z, dtype=np.float64), ref.shape).copy()
        dev = np.concatenate([x - self.x_op[j], z[:, None]], axis=1)
        u = self.e_op[j] - np.einsum("ij,ij->i", self.k[j], dev)
        v = np.clip(u, -self.max_voltage, self.max_voltage)
        e = ref - x[:, State.MOTOR_SPEED]
        # conditional anti-windup: integrate unless the output saturates and the error pushes further
        pushing = (u != v) & (np.sign(e) == np.sign(u - self.e_op[j]))
        self._z = np.where(pushing, z, z + self.dt * e)
        return v


def lqi(cfg: TaskConfig, seed: int = 0) -> LQI:
    """The report's ``lqi`` row: the scheduled LQI at ``cfg``'s period and voltage limit."""
    return LQI(dt=cfg.dt, max_voltage=cfg.max_voltage)
