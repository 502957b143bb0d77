"""Open-loop simulation of the plant: what a fluid-power engineer runs first (paper Figs 7-9)."""

from __future__ import annotations

import math
from collections.abc import Callable

import numpy as np
import numpy.typing as npt

from hydro_gym.dynamics import DEFAULT_SUBSTEP, STATE_NAMES, State, integrate
from hydro_gym.params import PlantParams

__all__ = ["simulate"]

Signal = float | Callable[[float], float]


def _as_signal(value: Signal, name: str) -> Callable[[float], float]:
    if callable(value):
        return value
    v = float(value)
    if not math.isfinite(v):
        raise ValueError(f"{name} must be finite, got {value!r}")
    return lambda t: v


def simulate(
    voltage: Signal,
    load_torque: Signal = 0.0,
    duration: float = 10.0,
    params: PlantParams | None = None,
    *,
    dt: float = 1e-3,
    substep: float = DEFAULT_SUBSTEP,
    x0: npt.ArrayLike | None = None,
) -> dict[str, npt.NDArray[np.float64]]:
    """Simulate the open-loop plant under a voltage and a load torque.

    Args:
        voltage: DC-motor voltage E [V], a constant or a callable of time [s].
        load_torque: load torque T_L on the hydraulic motor [N m], a constant or a callable of time.
        duration: simulated time [s].
        params: plant parameters; the paper's nominal plant by default.
        dt: output sample interval [s]; inputs are sampled and held over each interval.
        substep: RK4 sub-step [s]; each output interval takes ``ceil(dt / substep)`` sub-steps.
        x0: initial state ``[i, w_sw, theta, P, w_m]`` in SI units; rest by default.

    Returns:
        Arrays keyed ``time`` [s], ``current`` [A], ``swash_speed`` [rad/s], ``swash_angle``
        [rad], ``pressure`` [Pa], ``motor_speed`` [rad/s], ``voltage`` [V], ``load_torque``
        [N m], each of length ``round(duration / dt) + 1``.
    """
    params = PlantParams() if params is None else params
    if not (math.isfinite(duration) and duration > 0.0):
        raise ValueError(f"duration must be positive and finite, got {duration!r}")
    if not (math.isfinite(dt) and dt > 0.0):
        raise ValueError(f"dt must be positive and finite, got {dt!r}")
    if not (math.isfinite(substep) and substep > 0.0):
        raise ValueError(f"substep must be positive and finite, got {substep!r}")
    volt = _as_signal(voltage, "voltage")
    load = _as_signal(load_torque, "load_torque")
    n = int(round(duration / dt))
    substeps = max(1, math.ceil(dt / substep - 1e-9))
    x = np.zeros(State.SIZE) if x0 is None else np.array(x0, dtype=np.float64)
    if x.shape != (State.SIZE,) or not np.all(np.isfinite(x)):
        raise ValueError(f"x0 must be 5 finite numbers, got {x0!r}")
    t = np.arange(n + 1, dtype=np.float64) * dt
    states = np.empty((n + 1, State.SIZE))
    u_log = np.empty((n + 1, 2))
    states[0] = x
    p = params.to_array()
    for k in range(n):
        u = np.array([volt(t[k]), load(t[k])], dtype=np.float64)
        if not np.all(np.isfinite(u)):
            raise ValueError(f"non-finite input at t={t[k]:.6g} s: {u}")
        u_log[k] = u
        x = integrate(x, u, p, dt=dt, substeps=substeps)
        states[k + 1] = x
    u_log[n] = u_log[n - 1] if n > 0 else [volt(0.0), load(0.0)]
    out: dict[str, npt.NDArray[np.float64]] = {"time": t}
    for j, name in enumerate(STATE_NAMES):
        out[name] = states[:, j]
    out["voltage"] = u_log[:, 0]
    out["load_torque"] = u_log[:, 1]
    return out
