"""The Appendix II listing's model (``PlantParams(model="listing")``) against the listing itself.

The reference here is the s-function restated independently in NumPy, matrix by matrix as it is
printed (``A``, ``Bi``, ``BT``, ``Bs``, ``BL`` with the one repair, the fifth row of ``BL``), not
the kernel's scalar code. Every assertion states its tolerance.
"""

from __future__ import annotations

import math
from dataclasses import replace

import gymnasium
import numpy as np
import pytest

from hydro_gym.dynamics import Coef, State, coefficients, derivatives, drive_torques, integrate, linearize
from hydro_gym.equilibrium import holding_voltage, on_stop, operating_point
from hydro_gym.params import PlantParams

LISTING = PlantParams(model="listing")
# The listing's printed stop value (15*pi/180 = 0.261799 rounded to 0.2618); the kernel uses the exact radians.
THETA_MAX = LISTING.swash_stop_rad


def listing_sys(x: np.ndarray, e: float, t_load: float, p: PlantParams = LISTING) -> np.ndarray:
    """``sys=A*x+Bi*E+BT*Tsc+Bs*S1+BL*TL`` of the s-function's ``flag==1``, written as printed."""
    r, ind, kt, kb = p.resistance_ohm, p.inductance_h, p.torque_constant_nm_per_a, p.back_emf_v_s_per_rad
    jd, jsw = p.motor_rotor_inertia_kg_m2, p.swash_inertia_kg_m2
    bd, bsw = p.motor_viscous_nm_s_per_rad, p.swash_viscous_nm_s_per_rad
    tds, tdc, tswc, tmc = (
        p.motor_static_friction_nm,
        p.motor_coulomb_friction_nm,
        p.swash_coulomb_friction_nm,
        p.motor_friction_nm,
    )
    kp1, kp2, s1, s2 = (
        p.pressure_torque_k1_nm_per_pa,
        p.pressure_torque_k2_nm_per_pa_rad,
        p.barrel_torque_s1_nm,
        p.barrel_torque_s2_nm_per_rad,
    )
    kp = p.pump_speed_rad_s * p.n_pistons * p.piston_area_m2 * p.pitch_radius_m / math.pi
    be, vt = p.bulk_modulus_pa, p.pump_volume_m3 + p.motor_volume_m3
    ct = p.pump_leakage_m3_per_s_pa + p.motor_leakage_m3_per_s_pa
    dm, jm, bm = p.motor_displacement_m3_per_rad, p.motor_inertia_kg_m2, p.motor_damping_nm_s_per_rad
    x = np.array(x, dtype=np.float64)
    x1, x3 = x[0], x[2]
    asw, am = np.sign(x[1]), np.sign(x[4])
    tsc = tdc + tds + tswc + tmc
    a11, a12, a13, a14, a15 = -r / ind, -kb / ind, 0.0, 0.0, 0.0
    a21, a22, a23, a24, a25 = (
        kt / (jd + jsw),
        -(bd + bsw) / (jd + jsw),
        -s2 / (jd + jsw),
        (kp1 - kp2 * x3) / (jd + jsw),
        0.0,
    )
    a31, a32, a33, a34, a35 = 0.0, 1.0, 0.0, 0.0, 0.0
    a41, a42, a43, a44, a45 = 0.0, 0.0, be * kp / vt, -be * ct / vt, -be * dm / vt
    a51, a52, a53, a54, a55 = 0.0, 0.0, 0.0, dm / jm, -bm / jm
    if (x3 >= THETA_MAX and x1 > 0) or (x3 <= -THETA_MAX and x1 < 0):
        x[1] = 0.0
        a21 = a22 = a23 = a24 = 0.0
    del a22  # computed, and never used: row 2 of A reads a21, a23, a23, a24, a25
    a = np.array(
        [
            [a11, a12, a13, a14, a15],
            [a21, a23, a23, a24, a25],
            [a31, a32, a33, a34, a35],
            [a41, a42, a43, a44, a45],
            [a51, a52, a53, a54, a55],
        ]
    )
    bi = np.array([1 / ind, 0, 0, 0, 0])
    bt = np.array([0, -(asw + am) / (jd + jsw), 0, 0, 0])
    bs = np.array([0, -1 / (jd + jsw), 0, 0, 0])
    bl = np.array([0, 0, 0, 0, -1 / jm])  # the one repair: printed [0;0;0;-1/Jm], four rows
    return a @ x + bi * e + bt * tsc + bs * s1 + bl * t_load


def _points(rng: np.random.Generator, n: int) -> np.ndarray:
    """Random states well off the stop, both signs of every speed."""
    x = np.empty((n, 5))
    x[:, 0] = rng.uniform(-3, 3, n)
    x[:, 1] = rng.uniform(-5, 5, n)
    x[:, 2] = rng.uniform(-0.9, 0.9, n) * THETA_MAX
    x[:, 3] = rng.uniform(-5e6, 5e6, n)
    x[:, 4] = rng.uniform(-100, 100, n)
    return x


def test_model_field_validated():
    with pytest.raises(ValueError, match="PlantParams.model"):
        PlantParams(model="tables")
    assert PlantParams().model == "equations"
    assert coefficients(LISTING)[Coef.LISTING] == 1.0 and coefficients(PlantParams())[Coef.LISTING] == 0.0


def test_derivatives_equal_the_printed_sfunction_off_the_stop():
    """Off the stop, every row matches the printed matrices to 1e-12 relative (rounding only)."""
    rng = np.random.default_rng(0)
    x = _points(rng, 200)
    u = np.stack([rng.uniform(-24, 24, 200), rng.uniform(-5, 5, 200)], axis=1)
    got = derivatives(x, u, LISTING)
    want = np.array([listing_sys(xi, ui[0], ui[1]) for xi, ui in zip(x, u, strict=True)])
    scale = np.max(np.abs(want), axis=0)
    np.testing.assert_allclose(got / scale, want / scale, rtol=0, atol=1e-12)


@pytest.mark.parametrize("side", [1.0, -1.0])
def test_derivatives_equal_the_printed_sfunction_on_the_stop(side):
    """On the stop, with the current outward (held) or inward (free), to 1e-12 relative."""
    rng = np.random.default_rng(1)
    for current in (side * 2.0, -side * 0.5):
        for w_sw in (-3.0, 0.0, 4.0):
            for w_m in (-20.0, 0.0, 50.0):
                x = np.array([current, w_sw, side * THETA_MAX, rng.uniform(-3e6, 3e6), w_m])
                u = np.array([rng.uniform(-24, 24), 1.5])
                got = derivatives(x, u, LISTING)
                want = listing_sys(x, u[0], u[1])
                np.testing.assert_allclose(got, want, rtol=1e-12, atol=1e-9)
    held = derivatives([side * 2.0, 4.0, side * THETA_MAX, 1e6, 50.0], [side * 10.0, 0.0], LISTING)
    assert held[State.SWASH_ANGLE] == 0.0  # exactly: the angle is held
    assert (
        held[State.CURRENT] == (side * 10.0 - LISTING.resistance_ohm * side * 2.0) / LISTING.inductance_h
    )  # no back-EMF


def test_open_loop_steady_state_by_hand():
    """10 V from rest for 4 s: the listing's steady state on the stop, solved by hand, to 1e-9 relative.

    On the stop the branch zeroes the back-EMF, so ``i = E/R``; row 4 gives ``Kp theta_max = Ct P + Dm w``
    and row 5 (no Coulomb friction on the motor) ``Dm P = Bm w``.
    """
    p = LISTING
    e = 10.0
    kp = p.pump_speed_rad_s * p.n_pistons * p.piston_area_m2 * p.pitch_radius_m / math.pi
    ct = p.pump_leakage_m3_per_s_pa + p.motor_leakage_m3_per_s_pa
    dm, bm = p.motor_displacement_m3_per_rad, p.motor_damping_nm_s_per_rad
    w = kp * THETA_MAX / (dm + ct * bm / dm)
    pressure = bm * w / dm
    x = np.zeros(5)
    for _ in range(800):
        x = integrate(x, [e, 0.0], p, dt=5e-3)
    assert x[State.SWASH_ANGLE] == THETA_MAX  # exactly: held on the stop
    assert x[State.CURRENT] == pytest.approx(e / p.resistance_ohm, rel=1e-12)
    assert x[State.MOTOR_SPEED] == pytest.approx(w, rel=1e-9)
    assert x[State.PRESSURE] == pytest.approx(pressure, rel=1e-9)
    # The by-hand numbers, for the record: 107.5130 rad/s and 1.98764 MPa (the equations: 109.80 and 2.93).
    assert w == pytest.approx(107.5130, abs=1e-4) and pressure == pytest.approx(1.98764e6, rel=1e-5)
    np.testing.assert_allclose(on_stop(p, e)[[0, 2, 3, 4]], x[[0, 2, 3, 4]], rtol=1e-9)
    # The listing's speed state winds up on the stop: BT*Tsc + Bs*S1 with asw = -1, am = +1 leaves -S1/J.
    assert x[State.SWASH_SPEED] < -50.0
    x2 = integrate(x, [e, 0.0], p, dt=1.0, substeps=800)
    assert x2[State.SWASH_SPEED] - x[State.SWASH_SPEED] == pytest.approx(
        -p.barrel_torque_s1_nm / p.shaft_inertia, rel=1e-9
    )


def test_open_loop_slow_like_the_paper():
    """Fig 7a's "current settles at 2 A one second later": under the listing the stop is reached after ~1 s.

    The S2 damping (2.36 N m s/rad, 8.4x eq (27)'s) makes the plate creep; the equations reach the
    stop in tens of ms. Bounds: 0.5-3 s for the listing, under 0.2 s for the equations.
    """

    def stop_time(p: PlantParams) -> float:
        x = np.zeros(5)
        for k in range(1, 801):
            x = integrate(x, [10.0, 0.0], p, dt=5e-3)
            if x[State.SWASH_ANGLE] >= THETA_MAX:
                return k * 5e-3
        return math.inf

    assert 0.5 < stop_time(LISTING) < 3.0
    assert stop_time(PlantParams(odd_reversal=False)) < 0.2


def _agreeing_pair() -> tuple[PlantParams, PlantParams]:
    """The two models where they coincide: no Coulomb friction, B_d + B_sw = S2, eqs (9)-(10) as printed."""
    base = PlantParams(
        odd_reversal=False,
        swash_coulomb_friction_nm=0.0,
        motor_friction_nm=0.0,
        motor_viscous_nm_s_per_rad=2.36 - 0.28,  # B_d + B_sw = S2 = 2.36: the listing's a23 equals a22
    )
    return base, replace(base, model="listing")


def test_equal_to_the_equations_where_they_agree():
    """Off the stop, without friction, with B = S2: equal but for tan(theta) vs theta.

    All rows but the pressure's agree to 1e-12 relative; the pressure row's flow term differs by
    ``Kp (tan(theta) - theta)``, i.e. relative ``theta^2 / 3`` (< 3.4e-5 at |theta| < 0.01 rad).
    """
    eq, li = _agreeing_pair()
    rng = np.random.default_rng(2)
    x = _points(rng, 200)
    x[:, 2] *= 0.01 / THETA_MAX  # small angles
    u = np.stack([rng.uniform(-24, 24, 200), rng.uniform(-5, 5, 200)], axis=1)
    a, b = derivatives(x, u, eq), derivatives(x, u, li)
    for j in (0, 1, 2, 4):
        np.testing.assert_allclose(b[:, j], a[:, j], rtol=1e-12, atol=1e-12 * np.max(np.abs(a[:, j])))
    flow_eq = eq.flow_coefficient * np.tan(x[:, 2])
    np.testing.assert_allclose(
        b[:, 3] - a[:, 3],
        eq.bulk_modulus_pa / eq.total_volume * (eq.flow_coefficient * x[:, 2] - flow_eq),
        rtol=1e-6,
        atol=1e-3,
    )
    # A trajectory: 1 V for 0.3 s from rest stays below 0.05 rad; both models agree to 1e-3 of each range.
    xa = np.zeros(5)
    xb = np.zeros(5)
    traj_a, traj_b = [], []
    for _ in range(60):
        xa = integrate(xa, [1.0, 0.0], eq, dt=5e-3)
        xb = integrate(xb, [1.0, 0.0], li, dt=5e-3)
        traj_a.append(xa)
        traj_b.append(xb)
    ta, tb = np.array(traj_a), np.array(traj_b)
    assert np.max(np.abs(ta[:, 2])) < 0.05
    rng_a = np.max(np.abs(ta), axis=0)
    assert np.all(np.max(np.abs(ta - tb), axis=0) <= 1e-3 * rng_a)


def test_linearisation_matches_the_printed_a_matrix():
    """Off the stop, away from zero speeds, linearize() gives the printed A (row 2: a21, a23, a23, a24) to 1e-6."""
    p = LISTING
    x = np.array([1.0, 0.5, 0.1, 2e6, 40.0])
    a, b = linearize(x, [5.0, 0.0], p)
    j = p.shaft_inertia
    assert a[1, 1] == pytest.approx(-p.barrel_torque_s2_nm_per_rad / j, rel=1e-6)
    assert a[1, 2] == pytest.approx(
        -(p.barrel_torque_s2_nm_per_rad + p.pressure_torque_k2_nm_per_pa_rad * 2e6) / j, rel=1e-6
    )
    assert a[1, 3] == pytest.approx(
        (p.pressure_torque_k1_nm_per_pa - p.pressure_torque_k2_nm_per_pa_rad * 0.1) / j, rel=1e-6
    )
    assert a[3, 2] == pytest.approx(p.bulk_modulus_pa * p.flow_coefficient / p.total_volume, rel=1e-6)  # linear flow
    assert b[4, 1] == pytest.approx(-1.0 / p.motor_inertia_kg_m2, rel=1e-6)  # the repaired BL


def test_equilibria_follow_the_listing():
    """operating_point and holding_voltage give exact zeros of the listing's right-hand side (1e-9 of the scale)."""
    speeds = np.array([30.0, -30.0, 80.0])
    loads = np.array([0.0, 1.0, -2.0])
    x, e = operating_point(LISTING, speeds, loads)
    f = derivatives(x, np.stack([e, loads], axis=1), LISTING)
    scale = np.array([1e3, 1e3, 1.0, 1e9, 1e3])
    assert np.all(np.abs(f) <= 1e-9 * scale)
    v = holding_voltage(LISTING, x[:, State.SWASH_ANGLE], x[:, State.PRESSURE])
    # holding_voltage sees the motor at rest, so it differs from E by the motor's sgn(w_m) Tsc on the plate.
    tsc = LISTING.shaft_coulomb + LISTING.motor_friction_nm
    np.testing.assert_allclose(
        e - v, np.sign(speeds) * tsc * LISTING.resistance_ohm / LISTING.torque_constant_nm_per_a, rtol=1e-9
    )
    t = drive_torques(x, np.stack([e, loads], axis=1), LISTING)
    np.testing.assert_allclose(t, 0.0, atol=1e-9)


def test_env_keyword():
    env = gymnasium.make("hydro_gym:HydroSpeed-v0", plant_model="listing")
    assert env.unwrapped.config.base_params.model == "listing"
    obs, _ = env.reset(seed=0)
    for _ in range(50):
        obs, reward, terminated, truncated, _ = env.step(env.action_space.sample())
        assert np.all(np.isfinite(obs)) and not terminated
    env.close()
    table1 = gymnasium.make("hydro_gym:HydroSpeed-v0", params=PlantParams(motor_viscous_nm_s_per_rad=1.43))
    assert table1.unwrapped.config.base_params.motor_viscous_nm_s_per_rad == 1.43
    assert table1.unwrapped.config.base_params.model == "equations"
    via_params = gymnasium.make("hydro_gym:HydroSpeed-v0", params=LISTING)
    assert via_params.unwrapped.config.base_params.model == "listing"  # None keeps params.model
    with pytest.raises(ValueError, match="plant_model"):
        gymnasium.make("hydro_gym:HydroSpeed-v0", plant_model="table")


def test_listing_env_passes_the_checkers():
    """Gymnasium's and SB3's env checkers raise no warning on the listing's plant."""
    import warnings

    from gymnasium.utils.env_checker import check_env

    env = gymnasium.make("hydro_gym:HydroSpeed-v0", plant_model="listing").unwrapped
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        check_env(env, skip_render_check=True)
    sb3 = pytest.importorskip("stable_baselines3.common.env_checker")
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        sb3.check_env(env, warn=True)
