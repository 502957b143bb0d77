"""Operating points of the plant, built on the kernel's own torques (the physics is not restated).

One module for every equilibrium the package needs:

* :func:`operating_point`: the state and holding voltage that keep the motor at a speed under a
  load with the swashplate mid-stroke (the env's moving starts, the PID's angle feedforward);
* :func:`on_stop`: the steady state of a constant voltage that holds the swashplate on its stop
  (the open-loop runs of the paper's Figs 7-9, ``docs/MODEL.md``'s numbers);
* :func:`holding_voltage`: the voltage that holds the swashplate still at an angle and a pressure
  (the PID's voltage feedforward).

Each uses that the non-Coulomb torques of :func:`hydro_gym.dynamics.drive_torques` are affine in
the pressure (motor shaft, eq 30) and in the current (swashplate shaft, eq 27), so an equilibrium
is one torque evaluation at a reference point plus a division: whatever branch the kernel takes
(the odd extension for reversal, or eqs (9)-(10) as printed) the equilibrium follows it.

For the Appendix II listing's model (``PlantParams(model="listing")``, ``Coef.LISTING``) the same
balances hold with its three differences: the flow is linear in the angle (``Kp theta``, not
``Kp tan(theta)``), the motor has no Coulomb friction, and the motor's ``sgn(w_m) Tmc`` acts on
the swashplate (it is inside its ``drive_torques``); its stop holds whenever the current pushes
outward. Its explicit ``sgn`` friction has no stick band, so its equilibria with the swashplate at
rest are the exact zeros of its right-hand side (``sgn(0) = 0``).
"""

from __future__ import annotations

import math

import numpy as np
import numpy.typing as npt

from hydro_gym.dynamics import Coef, State, as_param_array, coefficients, drive_torques
from hydro_gym.params import PlantParams

__all__ = ["operating_point", "on_stop", "holding_voltage", "angle_feedforward"]

FloatArray = npt.NDArray[np.float64]
Plant = PlantParams | npt.ArrayLike | None


def _rows(params: Plant, n: int) -> FloatArray:
    """Coefficient rows broadcast to ``(n, N_COEF)``."""
    p = as_param_array(params, n)
    return np.ascontiguousarray(np.broadcast_to(p, (n, p.shape[1])))


def operating_point(
    params: Plant, speed: npt.ArrayLike, load_torque: npt.ArrayLike = 0.0, *, clip: bool = True
) -> tuple[FloatArray, FloatArray]:
    """Equilibrium ``(x, E)`` at motor speed ``speed`` [rad/s] under ``load_torque`` [N m].

    The motor slips at ``w`` when its non-Coulomb torque equals ``Tmc sgn(w)`` (eq 30), which
    fixes the pressure; the flow balance of eq (29) gives ``tan(theta) = (Dm w + Ct P) / Kp``
    (the listing's model: no ``Tmc`` on the motor and ``theta = (Dm w + Ct P) / Kp``); the
    swashplate rests when its net torque is zero (inside its stick band), which fixes the current,
    and eq (26) with no back-EMF the holding voltage ``E = R i``. With ``clip`` the angle is
    clipped to the stop and the current to the drive limit (inside the reachable envelope neither
    acts). ``speed == 0`` gives rest.

    Args:
        params: a :class:`PlantParams`, one coefficient row, or one row per speed.
        speed: motor speeds, scalar or ``(n,)``.
        load_torque: load torques, broadcast against ``speed``.
        clip: clip to the stop and the current limit.

    Returns:
        States ``(n, 5)`` and holding voltages ``(n,)``.
    """
    w, tl = np.broadcast_arrays(
        np.atleast_1d(np.asarray(speed, dtype=np.float64)), np.atleast_1d(np.asarray(load_torque, dtype=np.float64))
    )
    n = w.shape[0]
    rows = _rows(params, n)
    x = np.zeros((n, State.SIZE))
    x[:, State.MOTOR_SPEED] = w
    u = np.stack([np.zeros(n), tl], axis=1)
    listing = rows[:, Coef.LISTING] > 0.5
    t_m0 = drive_torques(x, u, rows)[:, 1]  # motor torque at P = 0
    t_mc = np.where(listing, 0.0, rows[:, Coef.TMC])  # the listing's motor row has no Coulomb term
    pressure = (t_mc * np.sign(w) - t_m0) / rows[:, Coef.DM]
    stroke = (rows[:, Coef.DM] * w + rows[:, Coef.CT] * pressure) / rows[:, Coef.KFLOW]
    theta = np.where(listing, stroke, np.arctan(stroke))  # the listing's flow is Kp theta
    x[:, State.PRESSURE] = pressure
    x[:, State.SWASH_ANGLE] = np.clip(theta, -rows[:, Coef.THETA_MAX], rows[:, Coef.THETA_MAX]) if clip else theta
    t_sw0 = drive_torques(x, u, rows)[:, 0]  # swashplate torque at i = 0
    current = -t_sw0 / rows[:, Coef.KT]
    x[:, State.CURRENT] = np.clip(current, -rows[:, Coef.I_MAX], rows[:, Coef.I_MAX]) if clip else current
    x[w == 0.0] = 0.0
    return x, rows[:, Coef.R] * x[:, State.CURRENT]


def angle_feedforward(params: Plant, speed: npt.ArrayLike, load_torque: npt.ArrayLike = 0.0) -> FloatArray:
    """Swashplate angle [rad] that holds the motor at ``speed`` (eqs 29-30), unclipped, same shape as ``speed``."""
    shape = np.shape(speed)
    x, _ = operating_point(params, speed, load_torque, clip=False)
    return x[:, State.SWASH_ANGLE].reshape(shape)


def holding_voltage(params: Plant, angle: npt.ArrayLike, pressure: npt.ArrayLike) -> FloatArray:
    """Voltage [V] that holds the swashplate still at ``angle`` under ``pressure``: ``E = R i``, ``T_sw(i) = 0``.

    Eq (27) with ``w_sw = 0`` and no Coulomb friction (the centre of the stick band), and eq (26)
    with no back-EMF. Broadcasts ``angle`` against ``pressure``; returns their broadcast shape.
    """
    th, pp = np.broadcast_arrays(np.asarray(angle, dtype=np.float64), np.asarray(pressure, dtype=np.float64))
    shape = th.shape
    n = max(1, th.size)
    rows = _rows(params, n)
    x = np.zeros((n, State.SIZE))
    x[:, State.SWASH_ANGLE] = th.reshape(-1)
    x[:, State.PRESSURE] = pp.reshape(-1)
    t_sw0 = drive_torques(x, np.zeros((n, 2)), rows)[:, 0]  # swashplate torque at i = 0
    return (rows[:, Coef.R] * (-t_sw0 / rows[:, Coef.KT])).reshape(shape)


def on_stop(params: PlantParams, voltage: float, load_torque: float = 0.0) -> FloatArray:
    """Steady state ``(5,)`` of a constant ``voltage`` that holds the swashplate on its stop.

    At the stop the swashplate is still, so the current is E/R (eq 26, or the drive limit), the
    flow is ``Kp tan(theta_max)`` and eqs (29)-(30) are linear in ``(P, w_m)`` once the motor slips.
    For the listing's model the flow is ``Kp theta_max``, the motor has no Coulomb friction, and
    the stop holds for any voltage (its branch is decided by the current's sign).

    Raises:
        ValueError: zero voltage; the load stalls the motor (``|Dm P|`` below ``Tmc + |T_L|``); or
            the voltage is too small to hold the swashplate on its stop.
    """
    sign = math.copysign(1.0, voltage) if voltage != 0.0 else 0.0
    if sign == 0.0:
        raise ValueError("on_stop needs a non-zero voltage")
    row = coefficients(params)
    listing = row[Coef.LISTING] > 0.5
    theta = sign * row[Coef.THETA_MAX]
    q = row[Coef.KFLOW] * (theta if listing else math.tan(theta))  # the listing's flow is Kp theta
    dm, bm, ct = row[Coef.DM], row[Coef.BM], row[Coef.CT]
    # Motor slips in the direction of the flow: Dm P = Bm w + sign Tmc + T_L, Dm w + Ct P = q
    # (the listing's motor row has no Tmc).
    tm = (0.0 if listing else sign * row[Coef.TMC]) + load_torque
    pressure, omega = np.linalg.solve(np.array([[ct, dm], [dm, -bm]]), np.array([q, tm]))
    if np.sign(omega) != sign and not listing:  # the listing's motor has no friction to stall it
        raise ValueError("the load stalls the motor; no slipping steady state")
    current = voltage / row[Coef.R]
    if row[Coef.I_MAX] < abs(current):
        current = sign * row[Coef.I_MAX]
    x = np.zeros(State.SIZE)
    x[State.CURRENT] = current
    x[State.SWASH_ANGLE] = theta
    x[State.PRESSURE] = pressure
    x[State.MOTOR_SPEED] = omega
    if listing:
        # The listing's stop holds while the current pushes outward (sign(E) = sign(i) here); its
        # swashplate speed *state* is not steady there (it integrates BT*Tsc + Bs*S1, see
        # hydro_gym.dynamics._rhs_listing) but no other state sees it, so it is returned as 0.
        return x
    # The stop only holds if the net torque pushes the swashplate outward.
    t_sw = drive_torques(x, [voltage, load_torque], row)[0]
    if sign * t_sw <= 0.0:
        raise ValueError("the voltage is too small to hold the swashplate on its stop")
    return x
