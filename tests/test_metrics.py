"""Metrics on synthetic signals with known answers (hydro_gym.metrics)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from hydro_gym.metrics import (
    effort_metrics,
    episode_metrics,
    iae,
    ise,
    itae,
    limit_cycle,
    load_disturbance_metrics,
    rms_action_change,
    steady_state_error,
    step_response_metrics,
    voltage_total_variation,
)

DT = 1e-4
T = np.arange(0.0, 2.0 + DT / 2, DT)
TAU = 0.05
A = 80.0


def first_order(a: float = A, y0: float = 0.0) -> np.ndarray:
    return y0 + a * (1.0 - np.exp(-T / TAU))


def test_first_order_step_known_answers():
    m = step_response_metrics(T, first_order(), A)
    # Rise 10-90 % of a first-order lag: tau ln 9; sampled at DT, so within one sample (+ rounding).
    assert m["rise_time_s"] == pytest.approx(TAU * math.log(9.0), abs=2 * DT)
    # 2 % settling: tau ln 50.
    assert m["settling_time_s"] == pytest.approx(TAU * math.log(50.0), abs=2 * DT)
    assert m["overshoot_pct"] == 0.0
    # IAE = A tau, ISE = A^2 tau / 2, ITAE = A tau^2 (window 40 tau: tails below 1e-15 relative).
    assert m["iae"] == pytest.approx(A * TAU, rel=1e-4)
    assert m["ise"] == pytest.approx(A**2 * TAU / 2.0, rel=1e-4)
    assert m["itae"] == pytest.approx(A * TAU**2, rel=1e-4)
    assert abs(m["steady_state_error"]) < 1e-9


def test_downward_step_from_nonzero_start_is_symmetric():
    up = step_response_metrics(T, first_order(60.0, 20.0), 80.0)
    down = step_response_metrics(T, first_order(-60.0, 80.0), 20.0)
    for key in ("rise_time_s", "settling_time_s", "overshoot_pct", "iae", "itae"):
        assert down[key] == pytest.approx(up[key], rel=1e-9, abs=1e-12), key


@pytest.mark.parametrize("zeta", [0.2, 0.5, 0.7])
def test_second_order_overshoot(zeta):
    wn = 30.0
    wd = wn * math.sqrt(1 - zeta**2)
    phi = math.acos(zeta)
    y = A * (1 - np.exp(-zeta * wn * T) * np.sin(wd * T + phi) / math.sqrt(1 - zeta**2))
    m = step_response_metrics(T, y, A)
    expected = 100.0 * math.exp(-zeta * math.pi / math.sqrt(1 - zeta**2))
    # Peak sampled at DT: error below (wn DT)^2-ish; 1e-3 % absolute.
    assert m["overshoot_pct"] == pytest.approx(expected, abs=1e-3)
    assert m["peak_time_s"] == pytest.approx(math.pi / wd, abs=2 * DT)


def test_step_at_t_step_and_window():
    t_step = 0.5
    y = np.where(T < t_step, 10.0, 10.0 + 40.0 * (1 - np.exp(-(T - t_step) / TAU)))
    m = step_response_metrics(T, y, 50.0, t_step=t_step)
    assert m["rise_time_s"] == pytest.approx(TAU * math.log(9.0), abs=2 * DT)
    assert m["itae"] == pytest.approx(40.0 * TAU**2, rel=1e-3)


def test_unsettled_is_nan_and_unreached_rise_is_nan():
    oscillating = A * (1.0 + 0.1 * np.sin(20 * T))
    m = step_response_metrics(T, oscillating, A, y0=0.0)
    assert math.isnan(m["settling_time_s"])
    short = 0.5 * first_order()
    m2 = step_response_metrics(T, short, A)
    assert math.isnan(m2["rise_time_s"]) and math.isnan(m2["settling_time_s"])
    assert m2["overshoot_pct"] == 0.0
    # Mean error over the last 10 %: A/2 to 1e-9 relative.
    assert m2["steady_state_error"] == pytest.approx(A / 2, rel=1e-9)


def test_integrals_and_steady_state_error_direct():
    t = np.linspace(0.0, 1.0, 1001)
    e = np.full_like(t, -2.0)
    assert iae(t, e) == pytest.approx(2.0, rel=1e-12)
    assert ise(t, e) == pytest.approx(4.0, rel=1e-12)
    assert itae(t, e) == pytest.approx(1.0, rel=1e-12)  # int_0^1 2 t dt
    assert steady_state_error(t, e) == pytest.approx(-2.0, rel=1e-12)
    ramp = t.copy()
    assert steady_state_error(t, ramp) == pytest.approx(0.95, abs=1e-3)  # mean over [0.9, 1]


def test_load_disturbance_triangle():
    t = np.linspace(0.0, 2.0, 2001)
    r = 50.0
    dip = np.interp(t, [0.0, 1.0, 1.1, 1.5, 2.0], [0.0, 0.0, 10.0, 0.0, 0.0])
    m = load_disturbance_metrics(t, r - dip, r, t_on=1.0, band=0.02)
    assert m["max_dip"] == pytest.approx(10.0, abs=1e-9)
    assert m["dip_time_s"] == pytest.approx(0.1, abs=1e-9)
    # Tolerance 2 % of 50 = 1 rad/s: the dip falls below it at 1.5 - 0.4/10 = 1.46 s, 0.46 s after the
    # onset (tolerance 1.5 samples of 1 ms).
    assert m["recovery_time_s"] == pytest.approx(0.46, abs=1.5e-3)
    never = load_disturbance_metrics(t, np.full_like(t, 40.0), r, t_on=1.0)
    assert math.isnan(never["recovery_time_s"])


def test_effort_metrics():
    v = np.array([24.0, -24.0, 24.0, -24.0])
    m = effort_metrics(v, current=[0.0, -3.5, 1.0, 2.0], pressure=[1e6, -7e6, 2e6, 0.0])
    assert m == {"rms_voltage": 24.0, "peak_current": 3.5, "peak_pressure": 7e6}


def test_episode_metrics_combines_all():
    y = first_order()
    series = {
        "time": T,
        "motor_speed": y,
        "reference": np.full_like(T, A),
        "voltage": np.ones_like(T),
        "current": np.ones_like(T),
        "pressure": np.ones_like(T),
    }
    m = episode_metrics(series, load_on=1.0)
    for key in (
        "rise_time_s",
        "overshoot_pct",
        "settling_time_s",
        "iae",
        "ise",
        "itae",
        "steady_state_error",
        "max_dip",
        "recovery_time_s",
        "rms_voltage",
        "peak_current",
        "peak_pressure",
    ):
        assert key in m
    assert m["recovery_time_s"] == 0.0


def test_rms_action_change_hand_computed():
    t = np.arange(7) * 0.1  # 0.0 .. 0.6 s, 6 actions + the repeated last entry
    a = np.array([0.0, 0.5, 0.5, 0.2, -0.2, 0.2, 0.2])
    # window from 0.3 s: actions 0.2, -0.2, 0.2 -> changes -0.4, 0.4 -> RMS 0.4 (exact up to rounding)
    assert rms_action_change(t, a, t_from=0.3) == pytest.approx(0.4, abs=1e-15)
    # no t_from: the last half, from (0 + 0.6) / 2 = 0.3 s, the same window
    assert rms_action_change(t, a) == pytest.approx(0.4, abs=1e-15)
    # the whole run: changes 0.5, 0, -0.3, -0.4, 0.4 -> sqrt((0.25 + 0.09 + 0.16 + 0.16) / 5)
    assert rms_action_change(t, a, t_from=0.0) == pytest.approx(math.sqrt(0.66 / 5), abs=1e-15)
    # the repeated last entry is not an action: a jump there counts for nothing
    b = np.array([0.1, 0.1, 0.1, 0.1, 0.1, 0.1, 0.9])
    assert rms_action_change(t, b, t_from=0.0) == 0.0
    # a window of one action has no change
    assert rms_action_change(t, a, t_from=0.55) == 0.0


def test_voltage_total_variation_hand_computed():
    assert voltage_total_variation([0.0, 12.0, -12.0, -12.0, 6.0, 6.0]) == pytest.approx(12 + 24 + 0 + 18 + 0, abs=0)
    assert voltage_total_variation([5.0]) == 0.0


def test_limit_cycle_flag_hand_computed():
    t = np.arange(0.0, 2.0 + 1e-9, 0.01)
    steady = np.full_like(t, 60.0)
    steady[t < 1.0] = 0.0  # a big transient before the last 0.5 s counts for nothing
    m = limit_cycle(t, steady, 60.0)
    assert m == {"final_peak_to_peak": 0.0, "limit_cycle": 0.0}
    # +-2 rad/s around 60: peak-to-peak 4 > 5 % of 60 = 3 -> a limit cycle
    osc = 60.0 + 2.0 * np.sign(np.sin(2 * np.pi * 10 * t + 0.1))
    m = limit_cycle(t, osc, 60.0)
    assert m["final_peak_to_peak"] == pytest.approx(4.0, abs=1e-12) and m["limit_cycle"] == 1.0
    # +-1 rad/s: peak-to-peak 2 < 3 -> none
    assert limit_cycle(t, 60.0 + 0.5 * (osc - 60.0), 60.0)["limit_cycle"] == 0.0


def test_episode_metrics_effort_after_settling():
    # settles at 0.1 s exactly (a step to the reference), holds 0.3, then dithers 0.4 / 0.2 from 1.0 s
    t = np.arange(0.0, 2.0 + 1e-9, 0.01)  # 201 samples, 200 actions (the last entry repeats)
    y = np.where(t >= 0.1, 60.0, 0.0)
    a = np.where(t >= 1.0 - 1e-9, 0.3 + 0.1 * (-1.0) ** np.arange(t.size), 0.3)
    a[-1] = a[-2]
    m = episode_metrics(
        {"time": t, "motor_speed": y, "reference": np.full_like(t, 60.0), "action": a, "voltage": 24.0 * a}
    )
    assert m["settling_time_s"] == pytest.approx(0.1, abs=1e-9)
    # actions from 0.10 s to 1.99 s: 190, so 189 changes: one of 0.1 (0.3 -> 0.4 at 1.00 s),
    # then 99 of 0.2 (1.00 -> 1.99 s), the rest 0
    assert m["rms_action_change"] == pytest.approx(math.sqrt((0.1**2 + 99 * 0.2**2) / 189), rel=1e-12)
    assert m["voltage_total_variation"] == pytest.approx(24.0 * (0.1 + 99 * 0.2), rel=1e-12)
    # never settled: the last half (actions from 1.0 s: 0.4, 0.2, ... 100 actions, 99 changes of 0.2)
    m = episode_metrics({"time": t, "motor_speed": 0.5 * y, "reference": np.full_like(t, 60.0), "action": a})
    assert math.isnan(m["settling_time_s"])
    assert m["rms_action_change"] == pytest.approx(0.2, rel=1e-12)


def test_batched_itae_and_overshoot_equal_the_one_dimensional_ones():
    # the tuner's batched scoring is the same function as the report's, column by column
    from hydro_gym.metrics import itae, overshoot_pct

    rng = np.random.default_rng(0)
    t = np.linspace(0.0, 1.5, 301)
    y = 60.0 * (1.0 - np.exp(-t[:, None] / rng.uniform(0.05, 0.3, 4))) + rng.normal(0, 0.5, (301, 4))
    batch_itae = itae(t, 60.0 - y, 0.0)
    batch_os = overshoot_pct(y, np.zeros(4), np.full(4, 60.0))
    for j in range(4):
        assert batch_itae[j] == pytest.approx(itae(t, 60.0 - y[:, j], 0.0), rel=1e-13)
        assert batch_os[j] == pytest.approx(overshoot_pct(y[:, j], 0.0, 60.0), rel=1e-13)
    assert overshoot_pct(np.array([0.0, 70.0, 60.0]), 0.0, 60.0) == pytest.approx(100.0 * 10.0 / 60.0)
    assert overshoot_pct(np.array([0.0, -70.0, -60.0]), 0.0, -60.0) == pytest.approx(100.0 * 10.0 / 60.0)
