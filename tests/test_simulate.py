"""The public open-loop simulator ``hydro_gym.simulate`` (the paper's Figs 7-9 scenarios)."""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest

import hydro_gym
from hydro_gym.dynamics import STATE_NAMES, integrate
from hydro_gym.equilibrium import on_stop
from hydro_gym.params import PlantParams

KEYS = ("time", *STATE_NAMES, "voltage", "load_torque")


def fig9_load(t: float) -> float:
    """Paper Fig 9: +5 N m from 2 s to 3 s, -5 N m from 6 s to 7 s."""
    if 2.0 <= t < 3.0:
        return 5.0
    if 6.0 <= t < 7.0:
        return -5.0
    return 0.0


def test_keys_shapes_and_units() -> None:
    r = hydro_gym.simulate(10.0, 0.0, duration=0.5, dt=1e-3)
    assert set(KEYS) <= set(r)
    n = round(0.5 / 1e-3) + 1
    for k in KEYS:
        assert r[k].shape == (n,) and r[k].dtype == np.float64, k
    np.testing.assert_allclose(r["time"], np.arange(n) * 1e-3, rtol=0, atol=1e-15)  # exact grid
    assert np.all(r["voltage"] == 10.0) and np.all(r["load_torque"] == 0.0)  # exact: held constants
    assert r["current"][0] == 0.0 and r["motor_speed"][0] == 0.0  # rest by default


def test_matches_repeated_integrate() -> None:
    p = PlantParams()
    r = hydro_gym.simulate(10.0, 0.0, duration=0.2, params=p, dt=5e-3)
    x = np.zeros(5)
    for k in range(40):
        x = integrate(x, [10.0, 0.0], p, dt=5e-3)
        got = np.array([r[name][k + 1] for name in STATE_NAMES])
        np.testing.assert_array_equal(got, x)  # exact: the same kernel and sub-steps


def test_fig8_load_pulses_leave_current_and_swashplate_unchanged() -> None:
    # Paper Sec 4.1: in open loop the load changes affect only the pressure and the motor speed; the
    # current and the swashplate (on its stop) do not change (exact: the stop decouples them).
    r = hydro_gym.simulate(10.0, fig9_load, duration=8.0, dt=1e-2)
    t = r["time"]
    late = t >= 1.5
    assert np.all(r["swash_angle"][late] == PlantParams().swash_stop_rad)
    assert np.all(r["swash_speed"][late] == 0.0)
    np.testing.assert_allclose(r["current"][late], 10.0 / 4.83, rtol=1e-12)
    # Pressure during the +5 N m pulse reaches the analytic loaded value (settles within 1 s: 1e-6).
    ss5 = on_stop(PlantParams(), 10.0, 5.0)
    k = np.searchsorted(t, 2.99)
    assert r["pressure"][k] == pytest.approx(ss5[3], rel=1e-6)
    assert r["load_torque"][k] == 5.0 and r["load_torque"][np.searchsorted(t, 6.5)] == -5.0
    # The -5 N m pulse overhauls the motor: pressure drops below the no-load value (strict).
    assert r["pressure"][np.searchsorted(t, 6.99)] < on_stop(PlantParams(), 10.0)[3]


def test_callable_voltage_reversal() -> None:
    r = hydro_gym.simulate(lambda t: 10.0 if t < 1.0 else -10.0, 0.0, duration=2.5, dt=5e-3)
    p = PlantParams()
    np.testing.assert_allclose(
        [r[n][-1] for n in STATE_NAMES], on_stop(p, -10.0), rtol=1e-6
    )  # 1.5 s after the reversal: within 1e-6 of the reversed steady state
    assert r["voltage"][0] == 10.0 and r["voltage"][-1] == -10.0


def test_x0_and_params() -> None:
    p = replace(PlantParams(), bulk_modulus_pa=5e9)
    ss = on_stop(p, 10.0)
    r = hydro_gym.simulate(10.0, 0.0, duration=0.1, params=p, x0=ss)
    # Starting at the analytic steady state it stays there (1e-9 relative: RK4 round-off only).
    for j, name in enumerate(STATE_NAMES):
        np.testing.assert_allclose(r[name], ss[j], rtol=1e-9, atol=0.0)


@pytest.mark.parametrize(
    "kwargs",
    [
        {"duration": 0.0},
        {"duration": math.inf},
        {"dt": -1e-3},
        {"substep": 0.0},
        {"x0": [0.0, 0.0, 0.0]},
        {"x0": [0.0, 0.0, math.nan, 0.0, 0.0]},
        {"voltage": math.nan},
        {"voltage": lambda t: math.inf},
    ],
)
def test_bad_arguments_raise(kwargs: dict) -> None:
    args = {"voltage": 10.0, "duration": 0.1, **kwargs}
    with pytest.raises(ValueError):
        hydro_gym.simulate(**args)
