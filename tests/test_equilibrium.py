"""hydro_gym.equilibrium: operating points from the kernel's torques, checked against hand algebra and the kernel."""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest

from hydro_gym.dynamics import State, coefficient_rows, derivatives, integrate
from hydro_gym.equilibrium import angle_feedforward, holding_voltage, on_stop, operating_point
from hydro_gym.params import PlantParams

NOMINAL = PlantParams(max_current_a=3.0)


def _hand_holding_voltage(p: PlantParams, theta: float, pressure: float) -> float:
    # eq (27) at rest with no Coulomb friction, odd extension: S1 sgn(theta) + (S2 + Kp2 |P|) theta - Kp1 P = Kt i
    s1 = p.barrel_torque_s1_nm * math.copysign(1.0, theta) if p.odd_reversal else p.barrel_torque_s1_nm
    kp2 = p.pressure_torque_k2_nm_per_pa_rad * (abs(pressure) if p.odd_reversal else pressure)
    torque = s1 + (p.barrel_torque_s2_nm_per_rad + kp2) * theta - p.pressure_torque_k1_nm_per_pa * pressure
    return p.resistance_ohm * torque / p.torque_constant_nm_per_a


@pytest.mark.parametrize("theta, pressure", [(0.1, 2.0e6), (-0.1, -2.0e6), (-0.05, 3.0e6), (0.2, -1.0e6)])
@pytest.mark.parametrize("odd", [True, False])
def test_holding_voltage_matches_hand_algebra_both_directions(theta, pressure, odd):
    # both reversal branches (the odd extension and eqs (9)-(10) as printed), 1e-12 relative
    p = replace(NOMINAL, odd_reversal=odd)
    assert holding_voltage(p, theta, pressure) == pytest.approx(_hand_holding_voltage(p, theta, pressure), rel=1e-12)


def test_holding_voltage_is_odd_on_the_default_plant():
    th, pp = np.array([0.05, 0.1, 0.2]), np.array([1e6, 2e6, 4e6])
    np.testing.assert_allclose(holding_voltage(NOMINAL, -th, -pp), -holding_voltage(NOMINAL, th, pp), rtol=1e-13)


@pytest.mark.parametrize("speed, load", [(60.0, 0.0), (-40.0, 0.0), (30.0, 2.0), (-75.0, -3.0)])
def test_operating_point_is_an_equilibrium_of_the_kernel(speed, load):
    # zero derivative (to 1e-9 of each state's scale), and the plant stays there for 0.5 s under its own voltage
    x, e = operating_point(NOMINAL, speed, load)
    u = np.array([e[0], load])
    d = derivatives(x[0], u, NOMINAL)
    assert np.all(np.abs(d) <= 1e-9 * np.array([1.0, 1.0, 1.0, 1e6, 100.0])), d
    y = integrate(x[0], u, NOMINAL, dt=0.5)
    np.testing.assert_allclose(y, x[0], rtol=1e-9, atol=1e-12)
    assert abs(x[0, State.SWASH_ANGLE]) < NOMINAL.swash_stop_rad  # a genuine mid-stroke hold


def test_operating_point_per_row_plants_and_rest():
    rows = coefficient_rows(NOMINAL, np.array([150.0, 250.0, 200.0]), np.array([1e9, 5e9, 2e9]))
    x, e = operating_point(rows, np.array([50.0, 50.0, 0.0]))
    # a faster pump needs a smaller angle for the same flow (tan theta = (Dm w + Ct P) / Kp, Kp ~ pump speed)
    assert x[0, State.SWASH_ANGLE] > x[1, State.SWASH_ANGLE] > 0.0
    assert np.all(x[2] == 0.0) and e[2] == 0.0


def test_angle_feedforward_hand_formula():
    w = 80.0
    p = NOMINAL
    pressure = (p.motor_damping_nm_s_per_rad * w + p.motor_friction_nm) / p.motor_displacement_m3_per_rad
    theta = math.atan((p.motor_displacement_m3_per_rad * w + p.total_leakage * pressure) / p.flow_coefficient)
    assert float(angle_feedforward(p, w)) == pytest.approx(theta, rel=1e-13)
    assert np.shape(angle_feedforward(p, np.array([10.0, 20.0]))) == (2,)


def test_on_stop_steady_state_and_refusals():
    x = on_stop(NOMINAL, 10.0)
    assert x[State.CURRENT] == pytest.approx(10.0 / NOMINAL.resistance_ohm, rel=1e-15)
    assert x[State.SWASH_ANGLE] == NOMINAL.swash_stop_rad
    assert x[State.MOTOR_SPEED] == pytest.approx(109.80, abs=0.01)  # docs/MODEL.md's operating point
    np.testing.assert_allclose(on_stop(NOMINAL, -10.0), -x, rtol=1e-15)
    with pytest.raises(ValueError, match="non-zero"):
        on_stop(NOMINAL, 0.0)
    with pytest.raises(ValueError, match="stalls"):
        on_stop(NOMINAL, 10.0, load_torque=2000.0)
