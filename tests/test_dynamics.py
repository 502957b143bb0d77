"""Physics of hydro_gym.dynamics: eqs (26)-(30) with stick-slip, the stop and the current limit.

Every assertion states its tolerance and why. "Exactly" means bitwise float64 equality: the
kernel is written so that sticking bodies, a swashplate held on its stop and mirrored inputs
give exact zeros / exact negatives, not merely small numbers.
"""

from __future__ import annotations

import math
from dataclasses import replace

import numba
import numpy as np
import pytest

from hydro_gym.dynamics import (
    DEFAULT_SUBSTEP,
    N_COEF,
    Coef,
    State,
    as_param_array,
    coefficient_rows,
    coefficients,
    derivatives,
    drive_torques,
    integrate,
    integrate_inplace,
    linearize,
)
from hydro_gym.equilibrium import on_stop
from hydro_gym.params import PlantParams
from hydro_gym.simulate import simulate

NOMINAL = PlantParams()
THETA_MAX = NOMINAL.swash_stop_rad


def run(x0, u, params=NOMINAL, duration=3.0, dt=5e-3, substeps=None):
    """Integrate ``duration`` seconds with the input held, through the public ``integrate``."""
    x = np.asarray(x0, dtype=np.float64)
    for _ in range(int(round(duration / dt))):
        x = integrate(x, u, params, dt=dt, substeps=substeps)
    return x


def analytic_jacobian(x, p: PlantParams):
    """df/dx written from eqs (26)-(30) while both bodies slip (Coulomb terms are constants)."""
    i, w_sw, th, pp, w_m = x
    j, b = p.shaft_inertia, p.shaft_damping
    beta, vt = p.bulk_modulus_pa, p.total_volume
    dm, jm = p.motor_displacement_m3_per_rad, p.motor_inertia_kg_m2
    kp1, kp2 = p.pressure_torque_k1_nm_per_pa, p.pressure_torque_k2_nm_per_pa_rad
    s2 = p.barrel_torque_s2_nm_per_rad
    return np.array(
        [
            # eq (26): di/dt = (E - R i - Kb w_sw)/L
            [-p.resistance_ohm / p.inductance_h, -p.back_emf_v_s_per_rad / p.inductance_h, 0, 0, 0],
            # eq (27): (Jd+Jsw) dw_sw/dt = Kt i - (Bd+Bsw) w_sw - S1 - (S2 + Kp2 P) th + Kp1 P - sgn Tc
            # (default odd extension: S1 sgn(th) and Kp2 |P| th, identical for th, P > 0)
            [p.torque_constant_nm_per_a / j, -b / j, -(s2 + kp2 * abs(pp)) / j, (kp1 - kp2 * np.sign(pp) * th) / j, 0],
            # eq (28)
            [0, 1, 0, 0, 0],
            # eq (29): Vt/beta dP/dt = Kp tan(th) - Dm w_m - Ct P
            [0, 0, beta * p.flow_coefficient / (vt * math.cos(th) ** 2), -beta * p.total_leakage / vt, -beta * dm / vt],
            # eq (30): Jm dw_m/dt = Dm P - Bm w_m - sgn Tmc - T_L
            [0, 0, 0, dm / jm, -p.motor_damping_nm_s_per_rad / jm],
        ]
    )


def pm_block(p: PlantParams):
    """The linear (P, w_m) block of eqs (29)-(30) while the motor slips and the swashplate is held."""
    beta, vt, dm = p.bulk_modulus_pa, p.total_volume, p.motor_displacement_m3_per_rad
    jm, bm = p.motor_inertia_kg_m2, p.motor_damping_nm_s_per_rad
    return np.array([[-beta * p.total_leakage / vt, -beta * dm / vt], [dm / jm, -bm / jm]])


# ---------------------------------------------------------------- steady states


@pytest.mark.parametrize(("voltage", "load"), [(10.0, 0.0), (10.0, 5.0), (-10.0, 0.0), (-10.0, -5.0), (24.0, 5.0)])
def test_steady_state_matches_analytic(voltage: float, load: float) -> None:
    x = run(np.zeros(5), [voltage, load], duration=3.0)
    ss = on_stop(NOMINAL, voltage, load)
    # 3 s is > 400 electrical (L/R = 6.9 ms) and > 40 hydraulic (1/15.4 s) time constants, so the
    # transient has decayed below float64 resolution: 1e-9 relative leaves room for RK4 round-off.
    np.testing.assert_allclose(x, ss, rtol=1e-9, atol=0.0)
    # On the stop the swashplate is exactly still, so the back-EMF is exactly zero and the current
    # is E/R up to rounding (1e-12 relative).
    assert x[State.SWASH_SPEED] == 0.0
    assert x[State.SWASH_ANGLE] == math.copysign(THETA_MAX, voltage)
    assert x[State.CURRENT] == pytest.approx(voltage / NOMINAL.resistance_ohm, rel=1e-12)


def test_steady_state_numbers() -> None:
    # The operating point quoted in docs/MODEL.md (perf/model_numbers.py), 1e-4 relative (5 digits).
    ss0 = on_stop(NOMINAL, 10.0)
    ss5 = on_stop(NOMINAL, 10.0, 5.0)
    assert ss0[State.CURRENT] == pytest.approx(2.0704, rel=1e-4)  # paper Fig 7a: "settles at 2 A"
    assert ss0[State.MOTOR_SPEED] == pytest.approx(109.80, rel=1e-4)
    assert ss0[State.PRESSURE] == pytest.approx(2.9291e6, rel=1e-4)
    assert ss5[State.PRESSURE] == pytest.approx(5.0197e6, rel=1e-4)
    assert ss5[State.MOTOR_SPEED] == pytest.approx(109.25, rel=1e-4)


# ---------------------------------------------------------------- stick-slip


def test_rest_at_zero_voltage_is_exact() -> None:
    # At 0 V the only torque on the swashplate is -S1 = -0.096 N m, below Tswc = 0.36 N m: held by friction.
    assert abs(-NOMINAL.barrel_torque_s1_nm) < NOMINAL.swash_coulomb_friction_nm
    np.testing.assert_array_equal(derivatives(np.zeros(5), [0.0, 0.0]), np.zeros(5))  # exact
    np.testing.assert_array_equal(run(np.zeros(5), [0.0, 0.0], duration=1.0), np.zeros(5))  # exact


@pytest.mark.parametrize("voltage", [0.5, -0.5])
def test_small_voltage_moves_nothing(voltage: float) -> None:
    # |Kt E/R - S1| <= 0.33 N m < Tswc: the swashplate never breaks away, so no flow, no pressure
    # and the motor stays exactly at rest (exact zeros, no chattering); the current is E/R (1e-12).
    x = run(np.zeros(5), [voltage, 0.0], duration=2.0)
    assert x[State.SWASH_SPEED] == 0.0 and x[State.SWASH_ANGLE] == 0.0
    assert x[State.PRESSURE] == 0.0 and x[State.MOTOR_SPEED] == 0.0
    assert x[State.CURRENT] == pytest.approx(voltage / NOMINAL.resistance_ohm, rel=1e-12)


def test_swashplate_breakaway_voltage() -> None:
    # Default (odd extension, S1 sgn(theta)): at theta = 0 the barrel torque vanishes, so breakaway
    # needs |Kt E/R| > Tswc: |E| > R Tswc/Kt = 0.766 V both ways. 1% either side.
    p = NOMINAL
    e0 = p.resistance_ohm * p.swash_coulomb_friction_nm / p.torque_constant_nm_per_a
    assert e0 == pytest.approx(0.7660, rel=1e-3)
    for e, moves in [(0.99 * e0, False), (1.01 * e0, True), (-0.99 * e0, False), (-1.01 * e0, True)]:
        x = run(np.zeros(5), [e, 0.0], duration=0.5)
        assert (x[State.SWASH_ANGLE] != 0.0) == moves, e


def test_swashplate_breakaway_voltage_literal() -> None:
    # Eqs (9)-(10) as printed (odd_reversal=False): breakaway from rest needs |Kt E/R - S1| > Tswc:
    # E > R (Tswc + S1)/Kt = 0.970 V or E < -R (Tswc - S1)/Kt = -0.562 V (S1 makes the thresholds
    # asymmetric). 1% either side.
    p = replace(NOMINAL, odd_reversal=False)
    e_pos = p.resistance_ohm * (p.swash_coulomb_friction_nm + p.barrel_torque_s1_nm) / p.torque_constant_nm_per_a
    e_neg = -p.resistance_ohm * (p.swash_coulomb_friction_nm - p.barrel_torque_s1_nm) / p.torque_constant_nm_per_a
    assert e_pos == pytest.approx(0.9702, rel=1e-3) and e_neg == pytest.approx(-0.5617, rel=1e-3)
    for e, moves in [(0.99 * e_pos, False), (1.01 * e_pos, True), (0.99 * e_neg, False), (1.01 * e_neg, True)]:
        x = run(np.zeros(5), [e, 0.0], params=p, duration=0.5)
        assert (x[State.SWASH_ANGLE] != 0.0) == moves, e


def _balanced_state(pressure: float) -> tuple[np.ndarray, np.ndarray]:
    """Rest with ``pressure`` trapped and a current that cancels the pressure torque on the swashplate."""
    p = NOMINAL
    i0 = (p.barrel_torque_s1_nm - p.pressure_torque_k1_nm_per_pa * pressure) / p.torque_constant_nm_per_a
    x0 = np.array([i0, 0.0, 0.0, pressure, 0.0])
    return x0, np.array([p.resistance_ohm * i0, 0.0])


def test_motor_sticks_below_breakaway_pressure() -> None:
    p = NOMINAL
    pb = p.breakaway_pressure  # Tmc/Dm = 0.899 MPa
    for pressure in (0.5e6, 0.85e6, -0.85e6):
        x0, u = _balanced_state(pressure)
        d = derivatives(x0, u)
        assert d[State.MOTOR_SPEED] == 0.0 and d[State.SWASH_SPEED] == 0.0  # exact: both stick
        x, t = x0, 0.0
        lam = p.bulk_modulus_pa * p.total_leakage / p.total_volume  # leak-down rate 3.38 1/s
        for _ in range(30):  # 0.15 s: |Kp1 dP| stays below Tswc, so the swashplate stays balanced
            x = integrate(x, u, p, dt=5e-3)
            t += 5e-3
            assert x[State.MOTOR_SPEED] == 0.0  # exact: |Dm P| < Tmc
            assert x[State.SWASH_SPEED] == 0.0 and x[State.SWASH_ANGLE] == 0.0  # exact
            # With both bodies stuck eq (29) is a pure leak-down: RK4 error of exp(-lam t) is ~1e-12.
            assert x[State.PRESSURE] == pytest.approx(pressure * math.exp(-lam * t), rel=1e-9)
        assert abs(pressure) < pb


@pytest.mark.parametrize("pressure", [0.95e6, -0.95e6])
def test_motor_breaks_away_above_breakaway_pressure(pressure: float) -> None:
    p = NOMINAL
    x0, u = _balanced_state(pressure)
    d = derivatives(x0, u)
    # Karnopp breakaway: the acceleration is (Dm P - sgn Tmc)/Jm (1e-12 relative, one formula).
    expected = (p.motor_displacement_m3_per_rad * pressure - math.copysign(p.motor_friction_nm, pressure)) / (
        p.motor_inertia_kg_m2
    )
    assert d[State.MOTOR_SPEED] == pytest.approx(expected, rel=1e-12)
    x = integrate(x0, u, p, dt=5e-3)
    assert math.copysign(1.0, x[State.MOTOR_SPEED]) == math.copysign(1.0, pressure)
    assert abs(x[State.MOTOR_SPEED]) > 0.1  # about 0.3 rad/s after 5 ms at 75 rad/s^2: clearly moving


def test_spinning_motor_stops_and_stays_stopped() -> None:
    # A motor coasting at 5 rad/s with no pump flow decelerates by (Tmc + Bm w)/Jm ~ 1500 rad/s^2,
    # stops within ~4 ms and must then stay exactly at rest (no sgn chattering around zero).
    x = np.array([0.0, 0.0, 0.0, 0.0, 5.0])
    speeds = []
    for _ in range(40):
        x = integrate(x, [0.0, 0.0], NOMINAL, dt=5e-3)
        speeds.append(x[State.MOTOR_SPEED])
    assert all(s == 0.0 for s in speeds[2:])  # exact zero from 10 ms on
    assert abs(x[State.PRESSURE]) < NOMINAL.breakaway_pressure  # the trapped pressure cannot restart it


def test_swashplate_holds_under_small_net_torque() -> None:
    # Angle held mid-stroke: S2 th + Kp2 P th + S1 - Kp1 P - Kt i small against Tswc -> exactly still.
    p = NOMINAL
    x = np.array([0.2, 0.0, 0.05, 0.0, 0.0])
    t_sw = drive_torques(x, [p.resistance_ohm * 0.2, 0.0])[0]
    assert abs(t_sw) < p.swash_coulomb_friction_nm
    d = derivatives(x, [p.resistance_ohm * 0.2, 0.0])
    assert d[State.SWASH_SPEED] == 0.0 and d[State.SWASH_ANGLE] == 0.0  # exact


# ---------------------------------------------------------------- the stop


@pytest.mark.parametrize("voltage", [10.0, -10.0, 24.0])
def test_no_windup_at_the_stop(voltage: float) -> None:
    x = run(np.zeros(5), [voltage, 0.0], duration=1.0)
    d = derivatives(x, [voltage, 0.0])
    # Exact: pushed outward on the stop, speed, acceleration and angle rate are all zero.
    assert x[State.SWASH_ANGLE] == math.copysign(THETA_MAX, voltage)
    assert x[State.SWASH_SPEED] == 0.0
    assert d[State.SWASH_SPEED] == 0.0 and d[State.SWASH_ANGLE] == 0.0
    assert drive_torques(x, [voltage, 0.0])[0] * voltage > 0.0  # genuinely pushed outward
    # Back-EMF is zero, so di/dt = (E - R i)/L and i -> E/R (1e-12 relative after 1 s = 145 L/R).
    assert x[State.CURRENT] == pytest.approx(voltage / NOMINAL.resistance_ohm, rel=1e-12)


def test_stop_absorbs_outward_momentum_and_releases_inward() -> None:
    ss = on_stop(NOMINAL, 10.0)
    hit = ss.copy()
    hit[State.SWASH_SPEED] = 5.0  # arriving at the stop at 5 rad/s
    x = integrate(hit, [10.0, 0.0], NOMINAL, dt=1e-3)
    assert x[State.SWASH_SPEED] == 0.0 and x[State.SWASH_ANGLE] == THETA_MAX  # exact: inelastic stop
    # Reversing the voltage pulls the swashplate off the stop: inward acceleration (strict sign).
    ss_rev = ss.copy()
    ss_rev[State.CURRENT] = -2.0
    assert derivatives(ss_rev, [-10.0, 0.0])[State.SWASH_SPEED] < 0.0
    x = run(ss, [-10.0, 0.0], duration=0.05)
    assert x[State.SWASH_ANGLE] < THETA_MAX


def test_current_limit_holds_exactly() -> None:
    p = replace(NOMINAL, max_current_a=3.0)
    x = np.zeros(5)
    for _ in range(400):
        x = integrate(x, [24.0, 0.0], p, dt=5e-3)
        assert abs(x[State.CURRENT]) <= 3.0  # exact bound: the projection clamps
    assert x[State.CURRENT] == 3.0  # 24 V / 4.83 ohm = 4.97 A > 3 A: sits exactly on the limit
    assert derivatives(x, [24.0, 0.0], p)[State.CURRENT] == 0.0
    np.testing.assert_allclose(x, on_stop(p, 24.0), rtol=1e-9)  # steady_state knows the limit


# ---------------------------------------------------------------- batching


def _random_batch(n: int, seed: int):
    rng = np.random.default_rng(seed)
    betas = rng.uniform(1.0e9, 5.0e9, n)
    speeds = rng.uniform(150.0, 250.0, n)
    rows = np.stack(
        [
            coefficients(replace(NOMINAL, bulk_modulus_pa=b, pump_speed_rad_s=w))
            for b, w in zip(betas, speeds, strict=True)
        ]
    )
    x = np.column_stack(
        [
            rng.uniform(-3, 3, n),
            rng.uniform(-5, 5, n),
            rng.uniform(-THETA_MAX, THETA_MAX, n),
            rng.uniform(-5e6, 5e6, n),
            rng.uniform(-100, 100, n),
        ]
    )
    x[::4, State.SWASH_SPEED] = 0.0  # some at rest to exercise the stick branches
    x[1::4, State.MOTOR_SPEED] = 0.0
    x[2::4, State.SWASH_ANGLE] = THETA_MAX  # some on the stop
    u = np.column_stack([rng.uniform(-24, 24, n), rng.uniform(-5, 5, n)])
    return x, u, rows


@pytest.mark.parametrize("n", [7, 600])  # 600 >= the threading threshold: parallel kernel too
def test_batched_equals_scalar(n: int) -> None:
    x, u, rows = _random_batch(n, seed=n)
    xb = integrate(x, u, rows, dt=5e-3)
    db = derivatives(x, u, rows)
    for k in range(n):
        # Exact: each batch element runs the same scalar code on its own row.
        np.testing.assert_array_equal(xb[k], integrate(x[k], u[k], rows[k], dt=5e-3))
        np.testing.assert_array_equal(db[k], derivatives(x[k], u[k], rows[k]))
    x_in = np.ascontiguousarray(x)
    integrate_inplace(x_in, np.ascontiguousarray(u), np.ascontiguousarray(rows), 5e-3, 4)
    np.testing.assert_array_equal(x_in, xb)  # exact: same kernel, 4 = ceil(5 ms / 1.25 ms)


def test_shared_row_equals_repeated_rows() -> None:
    x, u, _ = _random_batch(9, seed=3)
    shared = integrate(x, u, NOMINAL, dt=5e-3)
    repeated = integrate(x, u, np.tile(coefficients(NOMINAL), (9, 1)), dt=5e-3)
    np.testing.assert_array_equal(shared, repeated)  # exact
    np.testing.assert_array_equal(integrate(x, u, coefficients(NOMINAL), dt=5e-3), shared)  # exact


def test_input_validation() -> None:
    with pytest.raises(ValueError):
        integrate(np.zeros(4), [0.0, 0.0])
    with pytest.raises(ValueError):
        integrate(np.zeros(5), [0.0])
    with pytest.raises(ValueError):
        integrate(np.zeros((3, 5)), np.zeros((3, 2)), np.zeros((2, coefficients(NOMINAL).size)))
    with pytest.raises(ValueError):
        integrate(np.zeros(5), [0.0, 0.0], dt=0.0)
    with pytest.raises(ValueError):
        integrate(np.zeros(5), [0.0, 0.0], substeps=0)
    with pytest.raises(ValueError):
        as_param_array(np.zeros(3))
    x0 = np.zeros(5)
    integrate(x0, [10.0, 0.0])
    np.testing.assert_array_equal(x0, np.zeros(5))  # integrate returns a new array


# ---------------------------------------------------------------- reversal


@pytest.mark.parametrize("load", [0.0, 5.0])
def test_steady_states_antisymmetric(load: float) -> None:
    # On the stop the swashplate torque balance drops out, so even with S1 and Kp2 the steady state
    # is exactly odd: analytic exact, simulated to 1e-9 relative (see test_steady_state_matches_analytic).
    np.testing.assert_array_equal(on_stop(NOMINAL, -10.0, -load), -on_stop(NOMINAL, 10.0, load))
    a = run(np.zeros(5), [10.0, load], duration=3.0)
    b = run(np.zeros(5), [-10.0, -load], duration=3.0)
    np.testing.assert_allclose(b, -a, rtol=1e-9, atol=0.0)


def test_derivative_antisymmetry() -> None:
    # Default (odd extension): f(-x,-u) = -f(x,u) exactly, every row. Eqs (9)-(10) as printed
    # (odd_reversal=False): the sum is zero except in eq (27), where -S1 (constant) and -Kp2 P th
    # (even in (P, th)) do not flip: there it is exactly -2 (S1 + Kp2 P th)/J (1e-12 relative).
    x = np.array([1.0, 2.0, 0.1, 2.0e6, 50.0])
    u = np.array([10.0, 1.0])
    np.testing.assert_array_equal(derivatives(-x, -u), -derivatives(x, u))  # exact
    p = replace(NOMINAL, odd_reversal=False)
    s = derivatives(-x, -u, p) + derivatives(x, u, p)
    expected = -2.0 * (p.barrel_torque_s1_nm + p.pressure_torque_k2_nm_per_pa_rad * x[3] * x[2]) / p.shaft_inertia
    assert s[State.SWASH_SPEED] == pytest.approx(expected, rel=1e-12)
    assert np.all(s[[0, 2, 3, 4]] == 0.0)  # exact in eqs (26), (28)-(30)
    q = replace(p, barrel_torque_s1_nm=0.0, pressure_torque_k2_nm_per_pa_rad=0.0)
    np.testing.assert_array_equal(derivatives(-x, -u, q), -derivatives(x, u, q))  # exact


def _trajectory(voltage: float, p: PlantParams) -> np.ndarray:
    r = simulate(voltage, lambda t: 5.0 if 0.5 <= t < 0.7 else 0.0, 1.0, p, dt=5e-3)
    return np.column_stack([r[n] for n in ("current", "swash_speed", "swash_angle", "pressure", "motor_speed")])


def test_reversal_exact_by_default() -> None:
    # The odd extension makes the whole trajectory under (-E, -T_L) exactly the negative of
    # (+E, +T_L): every operation in the kernel is then odd-symmetric (bitwise).
    a = _trajectory(10.0, NOMINAL)
    r = simulate(-10.0, lambda t: -5.0 if 0.5 <= t < 0.7 else 0.0, 1.0, NOMINAL, dt=5e-3)
    b = np.column_stack([r[n] for n in ("current", "swash_speed", "swash_angle", "pressure", "motor_speed")])
    np.testing.assert_array_equal(b, -a)


def test_reversal_literal_is_not_antisymmetric() -> None:
    # Eqs (9)-(10) as printed: even with S1 = 0, -Kp2 P theta is even under (P, theta) -> (-P, -theta)
    # so the -E start-up differs from -(+E) by far more than round-off (> 1% of the current's peak).
    q = replace(NOMINAL, barrel_torque_s1_nm=0.0, odd_reversal=False)
    a = simulate(10.0, 0.0, 1.0, q, dt=5e-3)
    b = simulate(-10.0, 0.0, 1.0, q, dt=5e-3)
    gap = np.max(np.abs(b["current"] + a["current"])) / np.max(np.abs(a["current"]))
    assert gap > 1e-2
    # ... while without S1 and Kp2 the printed equations are exactly odd too (bitwise).
    q0 = replace(q, pressure_torque_k2_nm_per_pa_rad=0.0)
    a0 = _trajectory(10.0, q0)
    r = simulate(-10.0, lambda t: -5.0 if 0.5 <= t < 0.7 else 0.0, 1.0, q0, dt=5e-3)
    b0 = np.column_stack([r[n] for n in ("current", "swash_speed", "swash_angle", "pressure", "motor_speed")])
    np.testing.assert_array_equal(b0, -a0)


# ---------------------------------------------------------------- linearisation


@pytest.mark.parametrize("beta", [1.0e9, 1.45e9, 5.0e9])
@pytest.mark.parametrize("pump_speed", [150.0, 183.3, 250.0])
def test_small_signal_frequency(beta: float, pump_speed: float) -> None:
    p = replace(NOMINAL, bulk_modulus_pa=beta, pump_speed_rad_s=pump_speed)
    w0 = math.sqrt(beta * p.motor_displacement_m3_per_rad**2 / (p.total_volume * p.motor_inertia_kg_m2))
    assert p.hydraulic_natural_frequency == pytest.approx(w0, rel=1e-12)
    # Operating point: on the stop at 10 V (swashplate held, motor slipping at ~110-150 rad/s).
    ss = on_stop(p, 10.0)
    # Jacobian of `derivatives` on the (P, w_m) block by central differences: the block is linear
    # while the motor slips, so FD equals the analytic block to FD round-off (1e-7 relative).
    h = np.array([1.0, 1e-6])  # 1 Pa, 1 urad/s: w_m stays far from zero, P far from breakaway
    jac = np.empty((2, 2))
    for c, col in enumerate((State.PRESSURE, State.MOTOR_SPEED)):
        e = np.zeros(5)
        e[col] = h[c] * max(1.0, abs(ss[col]))
        dp = derivatives(ss + e, [10.0, 0.0], p)[[State.PRESSURE, State.MOTOR_SPEED]]
        dn = derivatives(ss - e, [10.0, 0.0], p)[[State.PRESSURE, State.MOTOR_SPEED]]
        jac[:, c] = (dp - dn) / (2 * e[col])
    np.testing.assert_allclose(jac, pm_block(p), rtol=1e-7)
    ev = np.linalg.eigvals(jac)
    wd = abs(ev[0].imag)
    # Damping (zeta = 0.08-0.13) lowers the ringing frequency by ~zeta^2/2 and leakage-damping
    # coupling (beta Ct Bm/(Vt Jm)) raises it by ~0.25%: the net shift is < 1% over the range.
    assert wd == pytest.approx(w0, rel=1e-2)
    # Simulated ringing: perturb the pressure by 0.2 MPa and time the zero crossings of w_m - w_ss.
    x0 = ss.copy()
    x0[State.PRESSURE] += 2.0e5
    r = simulate(10.0, 0.0, 0.25, p, dt=1e-4, x0=x0)
    y = r["motor_speed"] - ss[State.MOTOR_SPEED]
    t = r["time"]
    k = np.nonzero(np.signbit(y[1:]) != np.signbit(y[:-1]))[0]
    tc = t[k] - y[k] * (t[k + 1] - t[k]) / (y[k + 1] - y[k])  # linear interpolation of the crossing
    assert len(tc) >= 6
    w_sim = math.pi / np.mean(np.diff(tc[:6]))
    # A linear 2-state output crosses zero every pi/omega_d exactly; linear interpolation on a
    # 0.1 ms grid and RK4 phase error at 1.25 ms give < 1e-4 relative.
    assert w_sim == pytest.approx(wd, rel=1e-4)
    assert np.all(r["swash_speed"] == 0.0)  # exact: the swashplate stays on its stop throughout


def test_linearisation_eigenvalues_nominal() -> None:
    # The numbers quoted in docs/MODEL.md: -15.44 +- 137.36j at 1.45 GPa (1e-4 relative).
    ev = np.linalg.eigvals(pm_block(NOMINAL))
    assert ev[0].real == pytest.approx(-15.4417, rel=1e-4)
    assert abs(ev[0].imag) == pytest.approx(137.357, rel=1e-4)


@pytest.mark.parametrize(
    "x",
    [
        np.array([1.0, 2.0, 0.1, 2.0e6, 50.0]),
        np.array([-1.5, -3.0, -0.2, -3.0e6, -80.0]),
        np.array([0.5, 1.0, 0.2, -1.0e6, 20.0]),
    ],
)
def test_jacobian_matches_finite_differences(x: np.ndarray) -> None:
    # A smooth interior point: both bodies slipping (|w| >> stick window), |theta| < 15 deg,
    # no current limit, so eqs (26)-(30) are differentiable and the Coulomb terms are constants.
    # hydro_gym.linearize (central differences of the kernel) against the Jacobian by hand.
    u = np.array([10.0, 1.0])
    scale = np.array([1.0, 1.0, 0.01, 1.0e6, 10.0])  # a typical size of each state
    fd, b = linearize(x, u, NOMINAL)
    b_hand = [[1 / NOMINAL.inductance_h, 0], [0, 0], [0, 0], [0, 0], [0, -1 / NOMINAL.motor_inertia_kg_m2]]
    np.testing.assert_allclose(b, b_hand, rtol=1e-6, atol=1e-9)
    an = analytic_jacobian(x, NOMINAL)
    # Compare the effect of a typical change of each state (columns scaled by `scale`), so that a
    # coefficient multiplying a state in pascals is weighed like one multiplying amperes.
    fd_s, an_s = fd * scale, an * scale
    # Central differences: truncation O(h^2 f''') ~ 1e-12 relative (only tan and P*theta are
    # nonlinear) and round-off ~ eps |f| / 1e-6 ~ 1e-10 of a row's largest scaled entry; 1e-7 of it is
    # a comfortable bound that a 0.1% error in any coefficient (>= 1e-5 of a row) would break.
    for row in range(5):
        tol = 1e-7 * np.max(np.abs(an_s[row]))
        np.testing.assert_allclose(fd_s[row], an_s[row], rtol=0.0, atol=tol, err_msg=f"row {row}")


# ---------------------------------------------------------------- robustness


@pytest.mark.parametrize("max_current", [math.inf, 3.0])
def test_no_nan_over_random_inputs(max_current: float) -> None:
    rng = np.random.default_rng(42)
    n = 256
    betas = rng.uniform(1.0e9, 5.0e9, n)
    speeds = rng.uniform(150.0, 250.0, n)
    rows = np.stack(
        [
            coefficients(replace(NOMINAL, bulk_modulus_pa=b, pump_speed_rad_s=w, max_current_a=max_current))
            for b, w in zip(betas, speeds, strict=True)
        ]
    )
    x = np.zeros((n, 5))
    u = np.zeros((n, 2))
    # Physical bounds: the largest no-load speed is Kp(250 rad/s) tan(15 deg)/Dm = 151 rad/s; load
    # steps excite the lightly damped hydraulic mode, so allow 2x. Pressure: |Dm P| must balance at
    # most ~Bm*300 + Tmc + 5 N m + the inertial torque of that overshoot: 50 MPa is a loose ceiling.
    w_max = 2.0 * NOMINAL.flow_coefficient * 250.0 / 183.3 * math.tan(THETA_MAX) / NOMINAL.motor_displacement_m3_per_rad
    for k in range(400):  # 2 s at the env's 5 ms control period, inputs held 50 ms
        if k % 10 == 0:
            u = np.column_stack([rng.uniform(-24.0, 24.0, n), rng.uniform(-5.0, 5.0, n)])
        x = integrate(x, u, rows, dt=5e-3)
        assert np.all(np.isfinite(x))
        assert np.all(np.abs(x[:, State.SWASH_ANGLE]) <= THETA_MAX)  # exact bound: the stop projection
        assert np.all(np.abs(x[:, State.CURRENT]) <= max_current)  # exact bound (inf: trivially)
        assert np.all(np.abs(x[:, State.MOTOR_SPEED]) <= w_max)
        assert np.all(np.abs(x[:, State.PRESSURE]) <= 50e6)


# ---------------------------------------------------------------- integrator convergence


def _load_step_errors(substep: float, ref: np.ndarray) -> np.ndarray:
    """Relative max error per state of the 0.5 s load-step transient on the stop."""
    traj = _load_step_run(substep)
    return np.max(np.abs(traj - ref), axis=0) / np.maximum(np.max(np.abs(ref), axis=0), 1e-300)


def _load_step_run(substep: float) -> np.ndarray:
    # From the 10 V steady state, a 5 N m load step: a smooth transient (swashplate held, motor
    # slipping), so RK4's 4th order must show.
    x = on_stop(NOMINAL, 10.0)
    out = []
    n = round(5e-3 / substep)
    for _ in range(100):
        x = integrate(x, [10.0, 5.0], NOMINAL, dt=5e-3, substeps=n)
        out.append(x)
    return np.array(out)


def test_rk4_order_on_smooth_transient() -> None:
    ref = _load_step_run(0.15625e-3)
    e1 = _load_step_errors(2.5e-3, ref)[[State.PRESSURE, State.MOTOR_SPEED]]
    e2 = _load_step_errors(1.25e-3, ref)[[State.PRESSURE, State.MOTOR_SPEED]]
    # Halving the sub-step divides a 4th-order error by 16; require > 10 (order > 3.3).
    assert np.all(e1 / e2 > 10.0), (e1, e2)
    # Default sub-step: measured 8.0e-6 (pressure) and 4.6e-6 (motor speed) relative max error.
    assert np.all(e2 < 2e-5)


def test_startup_transient_accuracy() -> None:
    # The 10 V start-up from rest crosses three events (swashplate breakaway, motor breakaway, the
    # stop impact). The stop is resolved only to the sub-step (first order in time), so the current,
    # whose slope jumps by Kb w_sw/L ~ 270 A/s at impact, carries an O(h) error for a few L/R.
    def traj(substep: float) -> np.ndarray:
        r = simulate(10.0, 0.0, 1.0, NOMINAL, dt=5e-3, substep=substep)
        return np.column_stack([r[n] for n in ("current", "swash_speed", "swash_angle", "pressure", "motor_speed")])

    ref = traj(0.15625e-3)
    scale = np.max(np.abs(ref), axis=0)
    err = {h: np.max(np.abs(traj(h) - ref), axis=0) / scale for h in (DEFAULT_SUBSTEP, DEFAULT_SUBSTEP / 4)}
    # Measured at 1.25 ms with the stop impact located inside the sub-step (commit 1cfc48b): current
    # 3.7e-4, swash speed 3.8e-4, angle 8.7e-5, pressure 2.7e-4, motor speed 1.5e-4 (without the
    # location the current error is 3.4e-2). Bounds at ~2x the measurement.
    np.testing.assert_array_less(err[DEFAULT_SUBSTEP], [8e-4, 8e-4, 2e-4, 6e-4, 3e-4])
    # Quartering the sub-step shrinks every error (the stop-impact timing error included; for the
    # current partly by event-alignment luck: the reference itself differs from a 0.039 ms run by 8.6e-3).
    assert np.all(err[DEFAULT_SUBSTEP / 4] < err[DEFAULT_SUBSTEP]), err
    # After the impact transient has died out (t > 0.5 s) all states agree to 1e-3 relative.
    late = np.max(np.abs(traj(DEFAULT_SUBSTEP)[100:] - ref[100:]), axis=0) / scale
    assert np.all(late < 1e-3), late


def test_located_impact_has_no_back_emf_after_it() -> None:
    # One sub-step that contains the stop impact, against 512 sub-steps over the same interval: once
    # the swashplate is on the stop, w_sw = 0 and the back-EMF Kb w_sw vanishes, so the current follows
    # di/dt = (E - R i)/L. Measured error 1.3e-5 A; a sub-step that kept the back-EMF until its end
    # (the impact rounded to the grid) errs by ~Kb w_sw/L x the rest of the sub-step, ~0.1 A here.
    h, u = DEFAULT_SUBSTEP, np.array([10.0, 0.0])
    x = np.zeros(5)
    for _ in range(2000):
        nxt = integrate(x, u, NOMINAL, dt=h, substeps=1)
        if nxt[State.SWASH_ANGLE] >= NOMINAL.swash_stop_rad:
            break
        x = nxt
    assert x[State.SWASH_SPEED] > 1.0  # the plate arrives fast: the test would be vacuous otherwise
    one = integrate(x, u, NOMINAL, dt=h, substeps=1)
    ref = integrate(x, u, NOMINAL, dt=h, substeps=512)
    assert one[State.SWASH_SPEED] == 0.0 and one[State.SWASH_ANGLE] == NOMINAL.swash_stop_rad
    assert abs(one[State.CURRENT] - ref[State.CURRENT]) < 3e-5


def test_coefficient_columns_follow_the_dataclass() -> None:
    # each column holds the named quantity (a swapped pair of columns fails here)
    row = coefficients(NOMINAL)
    assert row.shape == (N_COEF,) and [c.value for c in Coef] == list(range(N_COEF))
    expected = {
        Coef.R: NOMINAL.resistance_ohm,
        Coef.L: NOMINAL.inductance_h,
        Coef.KT: NOMINAL.torque_constant_nm_per_a,
        Coef.KB: NOMINAL.back_emf_v_s_per_rad,
        Coef.J: NOMINAL.shaft_inertia,
        Coef.B: NOMINAL.shaft_damping,
        Coef.TC_SW: NOMINAL.shaft_coulomb,
        Coef.KP1: NOMINAL.pressure_torque_k1_nm_per_pa,
        Coef.KP2: NOMINAL.pressure_torque_k2_nm_per_pa_rad,
        Coef.S1: NOMINAL.barrel_torque_s1_nm,
        Coef.S2: NOMINAL.barrel_torque_s2_nm_per_rad,
        Coef.KFLOW: NOMINAL.flow_coefficient,
        Coef.BETA: NOMINAL.bulk_modulus_pa,
        Coef.VT: NOMINAL.total_volume,
        Coef.CT: NOMINAL.total_leakage,
        Coef.DM: NOMINAL.motor_displacement_m3_per_rad,
        Coef.JM: NOMINAL.motor_inertia_kg_m2,
        Coef.BM: NOMINAL.motor_damping_nm_s_per_rad,
        Coef.TMC: NOMINAL.motor_friction_nm,
        Coef.THETA_MAX: NOMINAL.swash_stop_rad,
        Coef.I_MAX: NOMINAL.max_current_a,
        Coef.OMEGA_EPS: NOMINAL.stick_window_rad_s,
        Coef.ODD_REVERSAL: 1.0,
        Coef.LISTING: 0.0,
    }
    assert set(expected) == set(Coef)
    for c, v in expected.items():
        assert row[c] == v, c.name


def test_coefficient_rows_equal_dataclass_replace() -> None:
    w = np.array([150.0, 183.3, 250.0])
    b = np.array([1e9, 1.45e9, 5e9])
    rows = coefficient_rows(NOMINAL, w, b)
    for k in range(3):
        ref = coefficients(replace(NOMINAL, pump_speed_rad_s=w[k], bulk_modulus_pa=b[k]))
        np.testing.assert_allclose(rows[k], ref, rtol=1e-15)
    with pytest.raises(ValueError, match="pump_speed"):
        coefficient_rows(NOMINAL, np.array([-1.0]), np.array([1e9]))


def test_the_kernel_is_serial_by_default_and_threads_give_the_same_bits():
    from hydro_gym import dynamics

    assert dynamics.threads() == 1  # the default: numba's threads lose to the serial loop on a loaded machine
    rng = np.random.default_rng(3)
    x0 = np.ascontiguousarray(rng.normal(0.0, 0.1, (1024, 5)))
    u = np.ascontiguousarray(np.tile([10.0, 0.0], (1024, 1)))
    p = np.ascontiguousarray(dynamics.coefficient_rows(PlantParams(), rng.uniform(150, 250, 1024), np.full(1024, 2e9)))
    a, b = x0.copy(), x0.copy()
    dynamics.integrate_inplace(a, u, p, 0.005, 5)
    try:
        dynamics.set_threads(2)
        assert dynamics.threads() == min(2, numba.config.NUMBA_NUM_THREADS)
        dynamics.integrate_inplace(b, u, p, 0.005, 5)
    finally:
        dynamics.set_threads(1)
    assert np.array_equal(a, b)
    for bad in (0, -1, 1.5, True):
        with pytest.raises(ValueError, match="threads must be a positive integer"):
            dynamics.set_threads(bad)
