"""The plant: eqs (26)-(30) of Humaidi & Olewi (2009), pure and batched. The only physics module.

State ``x = [i, w_sw, theta_sw, P_p, w_m]`` (indices in :class:`State`), inputs
``u = [E, T_L]`` (indices in :class:`Input`), parameters a flat coefficient row built by
:func:`coefficients` (columns :class:`Coef`). Every function takes a leading batch axis; a
parameter row may be shared by the whole batch (shape ``(N_COEF,)``) or given per element
(shape ``(batch, N_COEF)``), which is how a vector env gives each sub-env its own randomised
pump speed and bulk modulus: :func:`coefficient_rows` is the one route from a
:class:`~hydro_gym.params.PlantParams` and per-plant pump speeds and bulk moduli to those rows.

Three pieces of the model are not smooth, and each is handled once, here:

* **Coulomb friction (Karnopp stick-slip).** Integrating ``sgn(w)`` explicitly makes the
  velocity jump across zero every step (the chattering in the paper's Figs 7b and 15). Instead a
  body whose speed is within ``stick_window`` of zero and whose other torques do not exceed
  the breakaway torque sticks (zero acceleration), and after every sub-step a body whose speed
  crossed zero while the other torques are below breakaway is put exactly at rest.
* **The +-15 deg swashplate stop.** At the stop and pushed outward the stop's reaction cancels
  the net torque: acceleration and speed are zero, so the back-EMF vanishes and the current
  settles at exactly E/R. After each sub-step an angle past the stop is put back on it and an
  outward speed is absorbed (an inelastic stop).
* **The drive current limit** ``I_MAX``: the drive lowers its terminal voltage so the current
  cannot grow past the limit (``di/dt = 0`` at the limit when pushed outward).

``PlantParams(model="listing")`` (column ``Coef.LISTING``) swaps all three for the paper's
Appendix II s-function as printed (:func:`_rhs_listing`, which cites it line by line): explicit
``sgn`` friction, its stop branch decided by the current's sign, and no projection but the
drive's current limit and the held angle put on the stop it crossed. It needs no column beyond
the equations' own (``Tsc = TC_SW + TMC``; the listing only ever uses ``Jd + Jsw``, ``J``);
``odd_reversal`` and the stick window do not apply.

The kernels are compiled with numba (serial, and threaded with ``prange`` for large batches when asked:
:func:`set_threads`; both from the same source): a 5-state RK4 is far too small for NumPy's per-call overhead
to amortise, and a hand-written loop is what makes 10^6 env-steps per second possible.
"""

from __future__ import annotations

import math
import os
from enum import IntEnum
from typing import Any

import numba
import numpy as np
import numpy.typing as npt

from hydro_gym.params import PlantParams

__all__ = [
    "Coef",
    "N_COEF",
    "coefficients",
    "coefficient_rows",
    "flow_coefficients",
    "substeps_for",
    "linearize",
    "State",
    "Input",
    "STATE_NAMES",
    "STATE_UNITS",
    "DEFAULT_SUBSTEP",
    "derivatives",
    "integrate",
    "as_param_array",
    "drive_torques",
    "set_threads",
    "threads",
]

FloatArray = npt.NDArray[np.float64]


class Coef(IntEnum):
    """Columns of a kernel coefficient row (what :func:`coefficients` builds from a ``PlantParams``).

    The kernel takes plain float rows, so that each env of a vector env carries its own
    randomised plant; numba reads these members as integer constants.
    """

    R = 0  # armature resistance [ohm]
    L = 1  # armature inductance [H]
    KT = 2  # torque constant [N m / A]
    KB = 3  # back-EMF constant [V s / rad]
    J = 4  # Jd + Jsw, inertia on the swashplate shaft [kg m^2]
    B = 5  # Bd + Bsw, viscous damping on the swashplate shaft [N m s / rad]
    TC_SW = 6  # Tds + Tdc + Tswc, Coulomb friction on the swashplate shaft [N m]
    KP1 = 7  # pressure torque constant [N m / Pa]
    KP2 = 8  # pressure torque constant [N m / (Pa rad)]
    S1 = 9  # barrel torque constant [N m]
    S2 = 10  # barrel torque constant [N m / rad]
    KFLOW = 11  # pump flow coefficient Kp = w_rp N Ap Rp / pi [m^3 / s], eq (25)
    BETA = 12  # bulk modulus [Pa]
    VT = 13  # total compressed volume Vp + Vm [m^3]
    CT = 14  # total leakage Clp + Clm [m^3 / (s Pa)]
    DM = 15  # motor displacement [m^3 / rad]
    JM = 16  # motor + load inertia [kg m^2]
    BM = 17  # motor viscous damping [N m s / rad]
    TMC = 18  # motor Coulomb friction [N m]
    THETA_MAX = 19  # swashplate stop [rad]
    I_MAX = 20  # drive current limit [A] (inf: no limit, as in the paper)
    OMEGA_EPS = 21  # Karnopp stick window [rad/s]
    ODD_REVERSAL = 22  # 1.0: odd extension of eqs (9)-(10) to reversal; 0.0: as printed
    LISTING = 23  # 1.0: the Appendix II listing's model (PlantParams.model == "listing"); 0.0: eqs (26)-(30)


N_COEF = len(Coef)

_ROW_CACHE: dict[PlantParams, FloatArray] = {}


def coefficients(params: PlantParams) -> FloatArray:
    """The kernel coefficient row (columns :class:`Coef`) of one plant; read-only, cached per plant."""
    row = _ROW_CACHE.get(params)
    if row is None:
        p = params
        row = np.empty(N_COEF, dtype=np.float64)
        row[Coef.R] = p.resistance_ohm
        row[Coef.L] = p.inductance_h
        row[Coef.KT] = p.torque_constant_nm_per_a
        row[Coef.KB] = p.back_emf_v_s_per_rad
        row[Coef.J] = p.shaft_inertia
        row[Coef.B] = p.shaft_damping
        row[Coef.TC_SW] = p.shaft_coulomb
        row[Coef.KP1] = p.pressure_torque_k1_nm_per_pa
        row[Coef.KP2] = p.pressure_torque_k2_nm_per_pa_rad
        row[Coef.S1] = p.barrel_torque_s1_nm
        row[Coef.S2] = p.barrel_torque_s2_nm_per_rad
        row[Coef.KFLOW] = p.flow_coefficient
        row[Coef.BETA] = p.bulk_modulus_pa
        row[Coef.VT] = p.total_volume
        row[Coef.CT] = p.total_leakage
        row[Coef.DM] = p.motor_displacement_m3_per_rad
        row[Coef.JM] = p.motor_inertia_kg_m2
        row[Coef.BM] = p.motor_damping_nm_s_per_rad
        row[Coef.TMC] = p.motor_friction_nm
        row[Coef.THETA_MAX] = p.swash_stop_rad
        row[Coef.I_MAX] = p.max_current_a
        row[Coef.OMEGA_EPS] = p.stick_window_rad_s
        row[Coef.ODD_REVERSAL] = 1.0 if p.odd_reversal else 0.0
        row[Coef.LISTING] = 1.0 if p.model == "listing" else 0.0
        row.setflags(write=False)
        if len(_ROW_CACHE) < 4096:  # plants are few (the base plant and a handful of variants)
            _ROW_CACHE[params] = row
    return row


def coefficient_rows(
    base: PlantParams, pump_speed: npt.ArrayLike | None = None, bulk_modulus: npt.ArrayLike | None = None
) -> FloatArray:
    """Rows ``(n, N_COEF)`` of ``base`` with per-plant pump speeds [rad/s] and bulk moduli [Pa].

    Equal to ``coefficients(replace(base, pump_speed_rad_s=w, bulk_modulus_pa=b))`` row by row
    (the flow coefficient Kp of eq (25) is proportional to the pump speed), without building a
    dataclass per plant. Either argument may be ``None`` (the base value) or a scalar.
    """
    w = np.atleast_1d(np.asarray(base.pump_speed_rad_s if pump_speed is None else pump_speed, dtype=np.float64))
    b = np.atleast_1d(np.asarray(base.bulk_modulus_pa if bulk_modulus is None else bulk_modulus, dtype=np.float64))
    w, b = np.broadcast_arrays(w, b)
    if w.ndim != 1:
        raise ValueError(f"pump_speed and bulk_modulus must be scalars or 1-D, got shape {w.shape}")
    if not (np.all(np.isfinite(w)) and np.all(w > 0.0) and np.all(np.isfinite(b)) and np.all(b > 0.0)):
        raise ValueError("pump_speed and bulk_modulus must be positive and finite")
    rows = np.repeat(coefficients(base)[None, :], w.shape[0], axis=0)
    rows[:, Coef.KFLOW] = flow_coefficients(base, w)
    rows[:, Coef.BETA] = b
    return rows


def flow_coefficients(base: PlantParams, pump_speed: FloatArray) -> FloatArray:
    """The flow coefficient ``Kp`` of eq (25) of ``base`` at each pump speed [rad/s] (proportional to it)."""
    return base.flow_coefficient * (pump_speed / base.pump_speed_rad_s)


class State:
    """Indices of the state vector (paper's x1..x5)."""

    CURRENT = 0  # i [A]
    SWASH_SPEED = 1  # w_sw [rad/s]
    SWASH_ANGLE = 2  # theta_sw [rad]
    PRESSURE = 3  # P_p [Pa]
    MOTOR_SPEED = 4  # w_m [rad/s]
    SIZE = 5


class Input:
    """Indices of the input vector."""

    VOLTAGE = 0  # E [V]
    LOAD_TORQUE = 1  # T_L [N m]
    SIZE = 2


STATE_NAMES = ("current", "swash_speed", "swash_angle", "pressure", "motor_speed")
STATE_UNITS = ("A", "rad/s", "rad", "Pa", "rad/s")

#: Default integration sub-step [s]. RK4 at 1.25 ms with the stop impact located is accurate to
#: 3e-3 of each state's range or better on stop impacts and reversals, 1e-5 on smooth segments
#: (see docs/MODEL.md, "Integrator accuracy"); the fastest plant mode is |lambda| ~ 330 rad/s,
#: so |lambda h| ~ 0.4, far inside RK4's stability limit of 2.8.
DEFAULT_SUBSTEP = 1.25e-3


def substeps_for(dt: float, substep: float = DEFAULT_SUBSTEP) -> int:
    """RK4 sub-steps per interval ``dt``: ``ceil(dt / substep)``, at least 1 (the one place it is computed)."""
    if not (math.isfinite(dt) and dt > 0.0):
        raise ValueError(f"dt must be positive and finite, got {dt!r}")
    if not (math.isfinite(substep) and substep > 0.0):
        raise ValueError(f"substep must be positive and finite, got {substep!r}")
    return max(1, math.ceil(dt / substep - 1e-9))


_jit = numba.njit(cache=True, nogil=True)


@_jit
def _sgn(v: float) -> float:
    """MATLAB's ``sign``: -1, 0 or +1 (``sign(0) = 0``)."""
    if v > 0.0:
        return 1.0
    if v < 0.0:
        return -1.0
    return 0.0


@_jit
def _torques_listing(
    i: float, w_sw: float, th: float, pp: float, w_m: float, t_load: float, p: FloatArray
) -> tuple[float, float]:
    """The listing's row 2 times ``Jd+Jsw`` without ``-sgn(w_sw) Tsc``, and its row 5 times ``Jm``.

    ``T_sw = Kt i - S2 w_sw - S2 th + (Kp1 - Kp2 th) P - sgn(w_m) Tsc - S1`` and
    ``T_m = Dm P - Bm w_m - T_L`` (lines cited in :func:`_rhs_listing`).
    """
    tsc = p[Coef.TC_SW] + p[Coef.TMC]  # Tsc=Tdc+Tds+Tswc+Tmc
    s2 = p[Coef.S2]
    t_sw = (
        p[Coef.KT] * i
        - s2 * w_sw  # a23 where eq (27) has a22
        - s2 * th
        + (p[Coef.KP1] - p[Coef.KP2] * th) * pp
        - _sgn(w_m) * tsc
        - p[Coef.S1]
    )
    t_m = p[Coef.DM] * pp - p[Coef.BM] * w_m - t_load
    return t_sw, t_m


@_jit
def _rhs_listing(
    i: float, w_sw: float, th: float, pp: float, w_m: float, e: float, t_load: float, p: FloatArray
) -> tuple[float, float, float, float, float]:
    """The Appendix II s-function ``HydraulicSystem``, ``flag==1`` (the derivatives), as printed.

    Line by line (the listing's symbols; ``J = Jd+Jsw``):

    * ``asw=sign(x2);am=sign(x5);``: explicit signs of the *state* speeds (no stick-slip, so the
      friction chatters across zero as in the paper's Figs 7b and 15), taken before the stop branch;
    * ``Tsc=Tdc+Tds+Tswc+Tmc;``: all four Coulomb torques, the motor's ``Tmc`` included;
    * ``a11=-R/L;a12=-Kb/L``: row 1, eq (26) (back-EMF ``Kb x2``);
    * ``a21=Kt/J;a22=-(Bd+Bsw)/J;a23=-S2/J;a24=(Kp1-Kp2*x3)/J;a25=0`` and the matrix row
      ``a21, a23, a23, a24, a25``: row 2 uses ``a23`` where ``a22`` belongs, so the speed is damped
      by ``S2`` (2.36 N m s/rad) and ``Bd``, ``Bsw`` appear nowhere;
    * ``a32=1``: row 3, ``dx3/dt = x2``;
    * ``a43=Be*Kp/Vt;a44=-Be*Ct/Vt;a45=-Be*Dm/Vt``: row 4, flow *linear* in the angle (``Kp x3``,
      not eq (29)'s ``Kp tan(x3)``);
    * ``a54=Dm/Jm;a55=-Bm/Jm``: row 5, no Coulomb friction on the motor (it is in ``BT*Tsc``);
    * ``if (x3>=0.2618) & (x1>0), x(2)=0; a21=0; a22=0;a23=0; a24=0; ...`` (and the mirror
      ``x3<=-0.2618 & x1<0``): the stop, decided by the *current's* sign; with ``x(2)=0`` in
      ``A*x`` the angle is held (``dx3/dt = 0``) and the back-EMF vanishes, and with row 2 zeroed
      only ``BT*Tsc + Bs*S1`` is left in ``dx2/dt``: the speed *state* keeps integrating (the
      listing's ``x2=0``, ``x3=0.2618`` set local copies that only its outputs see);
    * ``Bi=[1/L;0;0;0;0]; BT=[0;-(asw+am)/J;0;0;0]; Bs=[0;-1/J;0;0;0]``;
    * ``BL=[0;0;0;-1/Jm]``: four rows for five states, so ``sys=A*x+...+BL*TL`` cannot be evaluated.
      **The one repair:** ``BL=[0;0;0;0;-1/Jm]``, the load on the motor speed (the evident intent,
      eq 30);
    * ``sys=A*x+Bi*E+BT*Tsc+Bs*S1+BL*TL``.

    The drive current limit ``I_MAX`` (inf by default, as in the listing) is applied as in
    :func:`_rhs`; it is the drive's, not the plant's.
    """
    j = p[Coef.J]
    th_max = p[Coef.THETA_MAX]
    asw = _sgn(w_sw)
    # The listing's branch: on the stop with the current pushing outward, x(2) = 0 in A*x.
    held = (th >= th_max and i > 0.0) or (th <= -th_max and i < 0.0)
    w_ax = 0.0 if held else w_sw
    di = (e - p[Coef.R] * i - p[Coef.KB] * w_ax) / p[Coef.L]
    i_max = p[Coef.I_MAX]
    if (i >= i_max and di > 0.0) or (i <= -i_max and di < 0.0):
        di = 0.0
    tsc = p[Coef.TC_SW] + p[Coef.TMC]
    if held:
        # a21..a24 = 0: only BT*Tsc + Bs*S1 remain.
        dw_sw = (-(asw + _sgn(w_m)) * tsc - p[Coef.S1]) / j
    else:
        t_sw, _ = _torques_listing(i, w_sw, th, pp, w_m, t_load, p)
        dw_sw = (t_sw - asw * tsc) / j
    dth = w_ax
    dp = p[Coef.BETA] / p[Coef.VT] * (p[Coef.KFLOW] * th - p[Coef.CT] * pp - p[Coef.DM] * w_m)
    dw_m = (p[Coef.DM] * pp - p[Coef.BM] * w_m - t_load) / p[Coef.JM]
    return di, dw_sw, dth, dp, dw_m


@_jit
def _slip_accel(omega: float, t_drive: float, t_c: float, inertia: float, eps: float) -> float:
    """Karnopp friction: acceleration of a body with drive torque ``t_drive`` and Coulomb ``t_c``."""
    if abs(omega) <= eps:
        if abs(t_drive) <= t_c:
            return 0.0  # static friction balances the drive: the body sticks
        return (t_drive - math.copysign(t_c, t_drive)) / inertia
    return (t_drive - math.copysign(t_c, omega)) / inertia


@_jit
def _torques(
    i: float, w_sw: float, th: float, pp: float, w_m: float, t_load: float, p: FloatArray
) -> tuple[float, float]:
    """Non-Coulomb torques on the swashplate shaft (eq 27) and the motor shaft (eq 30).

    For the listing's model (``Coef.LISTING``) the listing's row 2 instead, without its
    ``-sgn(w_sw) Tsc`` term (see :func:`_rhs_listing`), and its motor row, which has no Coulomb term.
    """
    if p[Coef.LISTING] > 0.5:
        return _torques_listing(i, w_sw, th, pp, w_m, t_load, p)
    if p[Coef.ODD_REVERSAL] > 0.5:
        # Odd extension of the paper's one-quadrant eqs (9)-(10) to reversal: the barrel torque S1
        # acts against the stroke and the Kp2 term scales with the pressure's magnitude, so the
        # drive under (-x, -u) is exactly the mirror image of (x, u).
        s1 = p[Coef.S1] * ((th > 0.0) - (th < 0.0))
        kp2 = p[Coef.KP2] * abs(pp) * th
    else:
        s1 = p[Coef.S1]  # eqs (9)-(10) as printed
        kp2 = p[Coef.KP2] * pp * th
    t_sw = p[Coef.KT] * i - p[Coef.B] * w_sw - s1 - p[Coef.S2] * th - kp2 + p[Coef.KP1] * pp
    t_m = p[Coef.DM] * pp - p[Coef.BM] * w_m - t_load
    return t_sw, t_m


@_jit
def _rhs(
    i: float, w_sw: float, th: float, pp: float, w_m: float, e: float, t_load: float, p: FloatArray
) -> tuple[float, float, float, float, float]:
    """Eqs (26)-(30) with stick-slip, the stop and the current limit, for one plant (or the listing's)."""
    if p[Coef.LISTING] > 0.5:
        return _rhs_listing(i, w_sw, th, pp, w_m, e, t_load, p)
    # eq (26): armature circuit.
    di = (e - p[Coef.R] * i - p[Coef.KB] * w_sw) / p[Coef.L]
    i_max = p[Coef.I_MAX]
    if (i >= i_max and di > 0.0) or (i <= -i_max and di < 0.0):
        di = 0.0  # the drive holds the current at its limit
    t_sw, t_m = _torques(i, w_sw, th, pp, w_m, t_load, p)
    eps = p[Coef.OMEGA_EPS]
    # eq (27): swashplate torque balance.
    dw_sw = _slip_accel(w_sw, t_sw, p[Coef.TC_SW], p[Coef.J], eps)
    # eq (28), with the stop absorbing outward motion.
    dth = w_sw
    th_max = p[Coef.THETA_MAX]
    if th >= th_max:
        if w_sw >= 0.0 and dw_sw > 0.0:
            dw_sw = 0.0
        if w_sw > 0.0:
            dth = 0.0
    elif th <= -th_max:
        if w_sw <= 0.0 and dw_sw < 0.0:
            dw_sw = 0.0
        if w_sw < 0.0:
            dth = 0.0
    # eq (29): pressure build-up, tan(theta) flow, total leakage Ct over Vt.
    dp = p[Coef.BETA] / p[Coef.VT] * (p[Coef.KFLOW] * math.tan(th) - p[Coef.DM] * w_m - p[Coef.CT] * pp)
    # eq (30): motor torque balance.
    dw_m = _slip_accel(w_m, t_m, p[Coef.TMC], p[Coef.JM], eps)
    return di, dw_sw, dth, dp, dw_m


@_jit
def _rk4(
    i: float, w_sw: float, th: float, pp: float, w_m: float, e: float, t_load: float, p: FloatArray, h: float
) -> tuple[float, float, float, float, float]:
    """One classical RK4 step of eqs (26)-(30), without projection."""
    hh = 0.5 * h
    a0, a1, a2, a3, a4 = _rhs(i, w_sw, th, pp, w_m, e, t_load, p)
    b0, b1, b2, b3, b4 = _rhs(i + hh * a0, w_sw + hh * a1, th + hh * a2, pp + hh * a3, w_m + hh * a4, e, t_load, p)
    c0, c1, c2, c3, c4 = _rhs(i + hh * b0, w_sw + hh * b1, th + hh * b2, pp + hh * b3, w_m + hh * b4, e, t_load, p)
    d0, d1, d2, d3, d4 = _rhs(i + h * c0, w_sw + h * c1, th + h * c2, pp + h * c3, w_m + h * c4, e, t_load, p)
    h6 = h / 6.0
    return (
        i + h6 * (a0 + 2.0 * b0 + 2.0 * c0 + d0),
        w_sw + h6 * (a1 + 2.0 * b1 + 2.0 * c1 + d1),
        th + h6 * (a2 + 2.0 * b2 + 2.0 * c2 + d2),
        pp + h6 * (a3 + 2.0 * b3 + 2.0 * c3 + d3),
        w_m + h6 * (a4 + 2.0 * b4 + 2.0 * c4 + d4),
    )


@_jit
def _project(
    i: float,
    w_sw: float,
    th: float,
    pp: float,
    w_m: float,
    w_sw_old: float,
    w_m_old: float,
    t_load: float,
    p: FloatArray,
) -> tuple[float, float, float, float, float]:
    """After a sub-step: the current limit, the stop, and sticking of bodies that crossed zero speed.

    The listing's model gets the current limit and its held angle put on the stop only: its stop
    and its friction are in its derivatives (:func:`_rhs_listing`), as in the s-function.
    """
    i_max = p[Coef.I_MAX]
    th_max = p[Coef.THETA_MAX]
    eps = p[Coef.OMEGA_EPS]
    if i > i_max:
        i = i_max
    elif i < -i_max:
        i = -i_max
    if p[Coef.LISTING] > 0.5:
        # The sub-step that reached the stop may end a little past it; the listing's branch holds
        # the angle from then on, so put it on the stop (the listing's own ``x3=0.2618``, where a
        # variable-step solver would have located the crossing). Its speed state is left alone.
        if (th > th_max and i > 0.0) or (th < -th_max and i < 0.0):
            th = th_max if th > 0.0 else -th_max
        return i, w_sw, th, pp, w_m
    if th >= th_max:
        th = th_max
        if w_sw > 0.0:
            w_sw = 0.0  # the stop absorbs the swashplate's momentum
    elif th <= -th_max:
        th = -th_max
        if w_sw < 0.0:
            w_sw = 0.0
    sw_cross = w_sw_old * w_sw < 0.0 or abs(w_sw) <= eps
    m_cross = w_m_old * w_m < 0.0 or abs(w_m) <= eps
    if sw_cross or m_cross:
        # Torques at rest (viscous terms vanish): below breakaway the body stops and sticks.
        t_sw, t_m = _torques(i, 0.0, th, pp, 0.0, t_load, p)
        if sw_cross and abs(t_sw) <= p[Coef.TC_SW]:
            w_sw = 0.0
        if m_cross and abs(t_m) <= p[Coef.TMC]:
            w_m = 0.0
    return i, w_sw, th, pp, w_m


@_jit
def _step_one(x: FloatArray, u: FloatArray, p: FloatArray, h: float, n: int) -> None:
    """``n`` RK4 sub-steps of length ``h`` on one plant, in place, each followed by the projection.

    A sub-step in which the swashplate reaches its stop is split at the impact time (from the
    quadratic extrapolation of the angle), so that the back-EMF vanishes when the stop is hit
    rather than up to one sub-step later: the event is located, not rounded to the grid.
    """
    i, w_sw, th, pp, w_m = x[0], x[1], x[2], x[3], x[4]
    e, t_load = u[0], u[1]
    th_max = p[Coef.THETA_MAX]
    for _ in range(n):
        h_left = h
        # Impact time from the quadratic th + w t + a t^2 / 2 = +-th_max, where it can fall inside
        # this sub-step (the swashplate within 0.05 rad of the stop it moves towards).
        if w_sw != 0.0:
            s = 1.0 if w_sw > 0.0 else -1.0
            dist = th_max - s * th
            if 0.0 < dist < 0.05:
                acc = s * _rhs(i, w_sw, th, pp, w_m, e, t_load, p)[1]
                v = abs(w_sw)
                disc = v * v + 2.0 * acc * dist
                if disc >= 0.0:
                    t_hit = 2.0 * dist / (v + math.sqrt(disc))
                    if t_hit < h:
                        w_sw_old, w_m_old = w_sw, w_m
                        i, w_sw, th, pp, w_m = _rk4(i, w_sw, th, pp, w_m, e, t_load, p, t_hit)
                        # Commit to the located impact: the angle is put on the stop (an error of
                        # O(jerk t^3), ~1e-6 rad) and the projection absorbs the speed, so the
                        # rest of the sub-step already sees zero back-EMF.
                        th = s * th_max
                        i, w_sw, th, pp, w_m = _project(i, w_sw, th, pp, w_m, w_sw_old, w_m_old, t_load, p)
                        h_left = h - t_hit
        w_sw_old, w_m_old = w_sw, w_m
        i, w_sw, th, pp, w_m = _rk4(i, w_sw, th, pp, w_m, e, t_load, p, h_left)
        i, w_sw, th, pp, w_m = _project(i, w_sw, th, pp, w_m, w_sw_old, w_m_old, t_load, p)
    x[0] = i
    x[1] = w_sw
    x[2] = th
    x[3] = pp
    x[4] = w_m


def _integrate_kernel(x: FloatArray, u: FloatArray, p: FloatArray, h: float, n: int) -> None:
    shared = p.shape[0] == 1
    for b in numba.prange(x.shape[0]):
        _step_one(x[b], u[b], p[0] if shared else p[b], h, n)


def _derivatives_kernel(x: FloatArray, u: FloatArray, p: FloatArray, out: FloatArray) -> None:
    shared = p.shape[0] == 1
    for b in numba.prange(x.shape[0]):
        r = _rhs(x[b, 0], x[b, 1], x[b, 2], x[b, 3], x[b, 4], u[b, 0], u[b, 1], p[0] if shared else p[b])
        for j in range(5):
            out[b, j] = r[j]


def _torques_kernel(x: FloatArray, u: FloatArray, p: FloatArray, out: FloatArray) -> None:
    shared = p.shape[0] == 1
    for b in range(x.shape[0]):
        out[b, 0], out[b, 1] = _torques(x[b, 0], x[b, 1], x[b, 2], x[b, 3], x[b, 4], u[b, 1], p[0] if shared else p[b])


# One source, two compilations: threads only pay off for large batches.
_integrate_serial = numba.njit(cache=True, nogil=True)(_integrate_kernel)
# No disk cache for the threaded one: numba's cache cannot tell two compilations of one function
# apart (numba issue #6845) and would hand the serial code to both.
_integrate_parallel = numba.njit(cache=False, nogil=True, parallel=True)(_integrate_kernel)
_derivatives_serial = numba.njit(cache=True, nogil=True)(_derivatives_kernel)
_torques_serial = numba.njit(cache=True, nogil=True)(_torques_kernel)
_PARALLEL_MIN_BATCH = 512


def _threads_from_env() -> int:
    raw = os.environ.get("HYDRO_GYM_THREADS", "1")
    try:
        n = int(raw)
    except ValueError:
        raise ValueError(f"HYDRO_GYM_THREADS must be a positive integer, got {raw!r}") from None
    if n < 1:
        raise ValueError(f"HYDRO_GYM_THREADS must be a positive integer, got {raw!r}")
    return n


#: Threads of the batched kernel. Serial by default: on a shared 2-core machine numba's threads lose to the
#: serial loop whenever another process runs (``perf/bench_threads.py`` measures both); a batch of
#: ``_PARALLEL_MIN_BATCH`` or more plants uses ``threads()`` threads when set above 1 (``set_threads`` or the
#: ``HYDRO_GYM_THREADS`` environment variable). Results are the same bit for bit: each plant is its own row.
_THREADS = _threads_from_env()


def set_threads(n: int) -> None:
    """Step large batches on ``n`` threads (1: serial, the default); at most numba's thread pool size."""
    global _THREADS
    if isinstance(n, bool) or not isinstance(n, int) or n < 1:
        raise ValueError(f"threads must be a positive integer, got {n!r}")
    _THREADS = min(n, int(numba.config.NUMBA_NUM_THREADS))  # type: ignore[attr-defined]


def threads() -> int:
    """The threads large batches are stepped on (see :func:`set_threads`)."""
    return _THREADS


def _kernel_for(batch: int) -> Any:
    if _THREADS > 1 and batch >= _PARALLEL_MIN_BATCH:
        numba.set_num_threads(_THREADS)
        return _integrate_parallel
    return _integrate_serial


def as_param_array(params: PlantParams | npt.ArrayLike | None, batch: int | None = None) -> FloatArray:
    """Coefficient rows of shape ``(1 or batch, N_COEF)`` from a ``PlantParams`` or an array."""
    if params is None:
        params = PlantParams()
    if isinstance(params, PlantParams):
        arr = coefficients(params)[None, :]
    else:
        arr = np.asarray(params, dtype=np.float64)
        if arr.ndim == 1:
            arr = arr[None, :]
        if arr.ndim != 2 or arr.shape[1] != N_COEF:
            raise ValueError(f"parameter array must have shape (N_COEF,) or (batch, {N_COEF}), got {arr.shape}")
    if batch is not None and arr.shape[0] not in (1, batch):
        raise ValueError(f"parameter rows ({arr.shape[0]}) do not match the batch ({batch})")
    return np.ascontiguousarray(arr)


def _prepare(x: npt.ArrayLike, u: npt.ArrayLike, params: PlantParams | npt.ArrayLike | None):
    xa = np.asarray(x, dtype=np.float64)
    ua = np.asarray(u, dtype=np.float64)
    scalar = xa.ndim == 1
    xb = np.array(np.atleast_2d(xa), dtype=np.float64, order="C", copy=True)
    if xb.ndim != 2 or xb.shape[1] != State.SIZE:
        raise ValueError(f"state must have shape (5,) or (batch, 5), got {xa.shape}")
    ub = np.atleast_2d(ua)
    if ub.ndim != 2 or ub.shape[1] != Input.SIZE:
        raise ValueError(f"input must have shape (2,) or (batch, 2) as [voltage, load_torque], got {ua.shape}")
    ub = np.ascontiguousarray(np.broadcast_to(ub, (xb.shape[0], Input.SIZE)), dtype=np.float64)
    pb = as_param_array(params, xb.shape[0])
    return xb, ub, pb, scalar


def derivatives(x: npt.ArrayLike, u: npt.ArrayLike, params: PlantParams | npt.ArrayLike | None = None) -> FloatArray:
    """dx/dt = f(x, u; p), eqs (26)-(30) with stick-slip friction, the stop and the current limit.

    Args:
        x: state, shape ``(5,)`` or ``(batch, 5)``, SI units (see :class:`State`).
        u: input ``[E, T_L]`` in V and N m, shape ``(2,)`` or ``(batch, 2)``.
        params: a :class:`PlantParams`, one coefficient row, or one row per batch element.

    Returns:
        The time derivative, the same shape as ``x``.
    """
    xb, ub, pb, scalar = _prepare(x, u, params)
    out = np.empty_like(xb)
    _derivatives_serial(xb, ub, pb, out)
    return out[0] if scalar else out


def drive_torques(x: npt.ArrayLike, u: npt.ArrayLike, params: PlantParams | npt.ArrayLike | None = None) -> FloatArray:
    """Non-Coulomb torques ``[T_sw, T_m]`` [N m] on the swashplate and motor shafts (eqs 27, 30)."""
    xb, ub, pb, scalar = _prepare(x, u, params)
    out = np.empty((xb.shape[0], 2))
    _torques_serial(xb, ub, pb, out)
    return out[0] if scalar else out


def integrate(
    x: npt.ArrayLike,
    u: npt.ArrayLike,
    params: PlantParams | npt.ArrayLike | None = None,
    dt: float = 5e-3,
    substeps: int | None = None,
) -> FloatArray:
    """Advance the plant by ``dt`` with the input held, by fixed-step RK4 with projection.

    The hand-written integrator (rather than ``scipy.integrate``) is deliberate: it is the hot
    path of every env step, it must handle stick-slip and the stop as projections between
    sub-steps, and it must run thousands of plants at once.

    Args:
        x: state, shape ``(5,)`` or ``(batch, 5)``.
        u: input ``[E, T_L]``, held constant over ``dt``; ``(2,)`` or ``(batch, 2)``.
        params: a :class:`PlantParams`, one coefficient row, or one row per batch element.
        dt: interval [s].
        substeps: number of RK4 sub-steps; default ``ceil(dt / DEFAULT_SUBSTEP)``.

    Returns:
        The state after ``dt``; a new array, the same shape as ``x``.
    """
    if substeps is None:
        substeps = substeps_for(dt)
    if not (math.isfinite(dt) and dt > 0.0):
        raise ValueError(f"dt must be positive and finite, got {dt!r}")
    if int(substeps) != substeps or substeps < 1:
        raise ValueError(f"substeps must be a positive integer, got {substeps!r}")
    xb, ub, pb, scalar = _prepare(x, u, params)
    kernel = _kernel_for(xb.shape[0])
    kernel(xb, ub, pb, dt / int(substeps), int(substeps))
    return xb[0] if scalar else xb


def integrate_inplace(x: FloatArray, u: FloatArray, p: FloatArray, dt: float, substeps: int) -> None:
    """Fast path for the envs: arrays already C-contiguous float64 of shapes (B,5), (B,2), (1|B,NP)."""
    _kernel_for(x.shape[0])(x, u, p, dt / substeps, substeps)


def linearize(
    x: npt.ArrayLike, u: npt.ArrayLike, params: PlantParams | npt.ArrayLike | None = None, rel_step: float = 1e-6
) -> tuple[FloatArray, FloatArray]:
    """Jacobians ``A = df/dx`` (5 x 5) and ``B = df/du`` (5 x 2) of :func:`derivatives` at ``(x, u)``.

    Central differences of the kernel's own right-hand side (so the linear model is the plant
    the envs step, not a restatement of it), with a step of ``rel_step`` times each
    coordinate's scale. Coulomb friction, the stop and the current limit are not smooth: at a
    point where a body is stuck (speed inside the Karnopp window) or the swashplate sits on its
    stop, the derivative is that of the active branch, so linearise at slipping, off-stop
    operating points (``hydro_gym.equilibrium`` gives them).
    """
    x0 = np.asarray(x, dtype=np.float64)
    u0 = np.asarray(u, dtype=np.float64)
    if x0.shape != (State.SIZE,) or u0.shape != (Input.SIZE,):
        raise ValueError(f"linearize takes one state (5,) and one input (2,), got {x0.shape} and {u0.shape}")
    scale_x = np.maximum(np.abs(x0), np.array([1e-3, 1e-3, 1e-4, 1e3, 1e-3]))
    scale_u = np.maximum(np.abs(u0), 1e-3)
    hx = rel_step * scale_x
    hu = rel_step * scale_u
    n, m = State.SIZE, Input.SIZE
    xs = np.repeat(x0[None, :], 2 * (n + m), axis=0)
    us = np.repeat(u0[None, :], 2 * (n + m), axis=0)
    for j in range(n):
        xs[2 * j, j] += hx[j]
        xs[2 * j + 1, j] -= hx[j]
    for j in range(m):
        us[2 * (n + j), j] += hu[j]
        us[2 * (n + j) + 1, j] -= hu[j]
    f = derivatives(xs, us, params)
    a = ((f[0 : 2 * n : 2] - f[1 : 2 * n : 2]) / (2.0 * hx[:, None])).T
    b = ((f[2 * n :: 2] - f[2 * n + 1 :: 2]) / (2.0 * hu[:, None])).T
    return a, b
