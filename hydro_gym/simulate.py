"""The plant without the env: open loop (paper Figs 7-9) or closed around a physical controller.

One loop serves both. :func:`simulate` holds a voltage signal (a constant or a callable of time)
or the output of a *physical controller* (anything with ``voltage(signals) -> volts``, signals
in SI units with the keys of :func:`hydro_gym.envs.spec.decode`) over each sample interval, on a
batch of plants at once: the paper's scenarios (no voltage limit, a fine control period) and the
PID tuner (many candidate controllers at once) both run here.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import Any, Protocol

import numpy as np
import numpy.typing as npt

from hydro_gym.dynamics import (
    DEFAULT_SUBSTEP,
    STATE_NAMES,
    Input,
    State,
    as_param_array,
    integrate_inplace,
    substeps_for,
)
from hydro_gym.params import PlantParams

__all__ = ["simulate", "signals_from_state", "PhysicalControllerLike"]

FloatArray = npt.NDArray[np.float64]
Signal = float | Callable[[float], Any]


class PhysicalControllerLike(Protocol):
    """A controller in physical units: the voltage [V] for the current SI signals, one per plant."""

    def voltage(self, signals: dict[str, FloatArray]) -> Any:
        """DC-motor voltage [V] for the signals (keys of :func:`signals_from_state`)."""
        ...


def signals_from_state(x: FloatArray, reference: npt.ArrayLike) -> dict[str, FloatArray]:
    """The SI signals a controller sees (the keys of :func:`hydro_gym.envs.spec.decode`) from plant states."""
    out = {name: x[:, j] for j, name in enumerate(STATE_NAMES)}
    r = np.broadcast_to(np.asarray(reference, dtype=np.float64), (x.shape[0],))
    out["reference"] = r
    out["error"] = r - x[:, State.MOTOR_SPEED]
    return out


def _as_profile(name: str, value: Any, batch: int) -> Callable[[float], FloatArray]:
    if callable(value):
        fn = value
        return lambda t: np.broadcast_to(np.asarray(fn(t), dtype=np.float64), (batch,))
    arr = np.broadcast_to(np.asarray(value, dtype=np.float64), (batch,))
    if not np.all(np.isfinite(arr)):
        raise ValueError(f"{name} must be finite, got {value!r}")
    return lambda t: arr


def simulate(
    voltage: Signal | PhysicalControllerLike,
    load_torque: Signal | npt.ArrayLike = 0.0,
    duration: float = 10.0,
    params: PlantParams | npt.ArrayLike | None = None,
    *,
    dt: float | None = None,
    substep: float = DEFAULT_SUBSTEP,
    x0: npt.ArrayLike | None = None,
    reference: Signal | npt.ArrayLike = 0.0,
    max_voltage: float = math.inf,
    batch: int = 1,
) -> dict[str, FloatArray]:
    """Simulate the plant under a held voltage signal or a physical controller's voltage.

    At each sample ``t_k`` the voltage (the signal at ``t_k``, or the controller's output for the
    state and the set value ``r(t_k)``) is clipped to ``+-max_voltage`` and held with the load
    ``T_L(t_k)`` over ``[t_k, t_k + dt]``, as the env does. The drive current limit is the plant's
    ``max_current_a``.

    Args:
        voltage: DC-motor voltage E [V], a constant or a callable of time [s] (open loop), or a
            controller with ``voltage(signals)`` (closed loop; its batch must match ``batch``).
        load_torque: load torque T_L on the hydraulic motor [N m]: a constant, one per plant, or a
            callable of time.
        duration: simulated time [s].
        params: a :class:`PlantParams`, one coefficient row, or ``batch`` rows; the paper's nominal
            plant by default.
        dt: sample interval [s]; default ``controller.dt`` in closed loop, 1 ms in open loop.
        substep: RK4 sub-step [s]; each interval takes :func:`hydro_gym.dynamics.substeps_for` sub-steps.
        x0: initial state(s) ``[i, w_sw, theta, P, w_m]``, ``(5,)`` or ``(batch, 5)``; rest by default.
        reference: set value [rad/s] the controller sees (scalar, one per plant, or a callable of time).
        max_voltage: voltage limit [V] (inf: the paper's ideal source).
        batch: number of plants.

    Returns:
        ``time`` ``(n+1,)`` with ``n = round(duration / dt)``, and the states (names of
        :data:`hydro_gym.dynamics.STATE_NAMES`), ``voltage`` and ``load_torque`` (and ``reference``
        in closed loop): shape ``(n+1,)`` for an open-loop signal on one plant, ``(n+1, batch)``
        otherwise. Inputs are zero-order held: ``voltage[k]`` acts over ``[t_k, t_k+1]`` (the last
        entry of an open-loop signal repeats the one before; a controller's is its output at the end).
    """
    closed = hasattr(voltage, "voltage") and callable(voltage.voltage)  # type: ignore[union-attr]
    if not (math.isfinite(duration) and duration > 0.0):
        raise ValueError(f"duration must be positive and finite, got {duration!r}")
    h = float(dt) if dt is not None else (float(voltage.dt) if closed else 1e-3)  # type: ignore[union-attr]
    substeps = substeps_for(h, substep)
    if int(batch) != batch or batch < 1:
        raise ValueError(f"batch must be a positive integer, got {batch!r}")
    p = as_param_array(params, batch)
    if x0 is None:
        x = np.zeros((batch, State.SIZE))
    else:
        x0a = np.asarray(x0, dtype=np.float64)
        if x0a.shape not in ((State.SIZE,), (batch, State.SIZE)) or not np.all(np.isfinite(x0a)):
            raise ValueError(f"x0 must be 5 finite numbers (or one row per plant), got {x0!r}")
        x = np.array(np.broadcast_to(x0a, (batch, State.SIZE)), dtype=np.float64)
    x = np.ascontiguousarray(x)
    load_fn = _as_profile("load_torque", load_torque, batch)
    ref_fn = _as_profile("reference", reference, batch)
    volt_fn = None if closed else _as_profile("voltage", voltage, batch)
    n = int(round(duration / h))
    t = np.arange(n + 1, dtype=np.float64) * h
    states = np.empty((n + 1, batch, State.SIZE))
    volts = np.empty((n + 1, batch))
    refs = np.empty((n + 1, batch))
    loads = np.empty((n + 1, batch))
    u = np.zeros((batch, Input.SIZE))
    for k in range(n + 1):
        states[k] = x
        r = ref_fn(t[k])
        refs[k] = r
        loads[k] = load_fn(t[k])
        if closed:
            v = voltage.voltage(signals_from_state(x, r))  # type: ignore[union-attr]
        else:
            v = volt_fn(t[k])  # type: ignore[misc]
        volts[k] = np.clip(v, -max_voltage, max_voltage)
        if not (np.all(np.isfinite(volts[k])) and np.all(np.isfinite(loads[k]))):
            raise ValueError(f"non-finite input at t={t[k]:.6g} s: voltage {volts[k]}, load {loads[k]}")
        if k == n:
            break
        u[:, Input.VOLTAGE] = volts[k]
        u[:, Input.LOAD_TORQUE] = loads[k]
        integrate_inplace(x, u, p, h, substeps)
    if n > 0 and not closed:  # a held signal: the last sample repeats the one before
        volts[n] = volts[n - 1]
        loads[n] = loads[n - 1]
    squeeze = (not closed) and batch == 1
    out: dict[str, FloatArray] = {"time": t}
    for j, name in enumerate(STATE_NAMES):
        out[name] = states[:, 0, j] if squeeze else states[:, :, j]
    out["voltage"] = volts[:, 0] if squeeze else volts
    out["load_torque"] = loads[:, 0] if squeeze else loads
    if closed:
        out["reference"] = refs
    return out
