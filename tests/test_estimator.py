"""The state estimator between the sensors and the model-based baselines (baselines/estimator.py)."""

from __future__ import annotations

import hashlib

import numpy as np
import pytest

from baselines.estimator import StateEstimator
from baselines.lqi import lqi_adaptive
from baselines.mpc import mpc_adaptive, mpc_oracle
from baselines.tune import tuned_pid_fc, tuned_pid_robust
from hydro_gym.benchmark.scoring import run_suite, score_suite
from hydro_gym.benchmark.suites import build_suites
from hydro_gym.controllers import rollout
from hydro_gym.dynamics import State, coefficient_rows, integrate_inplace
from hydro_gym.envs.config import SENSORS, TaskConfig
from hydro_gym.envs.vector import HydroSpeedVectorEnv
from hydro_gym.equilibrium import operating_point


def _trajectory(n_steps: int = 400) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """A known trajectory of the base plant (pump 200 rad/s, 3 GPa): from the 50 rad/s operating point under its
    holding voltage plus a 1 V, 2 Hz sine (the speed moves between 50 and 58 rad/s); the rows, the voltages and
    the true states after each step."""
    cfg = TaskConfig()
    rows = coefficient_rows(cfg.base_params, 200.0, 3.0e9)
    x_op, e_op = operating_point(rows, np.array([50.0]), np.array([0.0]))
    x = np.ascontiguousarray(x_op, dtype=np.float64).copy()
    t = cfg.dt * np.arange(n_steps)
    volts = e_op[0] + 1.0 * np.sin(2.0 * np.pi * 2.0 * t)
    states = np.empty((n_steps, State.SIZE))
    for k in range(n_steps):
        integrate_inplace(x, np.array([[volts[k], 0.0]]), rows, cfg.dt, cfg.substeps)
        states[k] = x[0]
    return rows, volts, states


def test_identity_without_conditions() -> None:
    """With no condition declared (and no delay to find) the estimate is the measurement, bit for bit."""
    rows, volts, states = _trajectory(200)
    est = StateEstimator(TaskConfig(), 1)
    for k in range(1, states.shape[0]):
        y = states[k : k + 1].astype(np.float32).astype(np.float64)  # the observation's rounding
        out = est.observe(y, volts[k - 1 : k], rows, np.zeros(1))
        assert not est.engaged.any()
        np.testing.assert_array_equal(out, y)
    assert est.delay.tolist() == [0]


def test_reduces_the_speed_error_under_sensors() -> None:
    """Under SENSORS (1.2 rad/s of noise, a 1.23 rad/s quantum) on a known trajectory, the estimate's speed error
    has at most an eighth of the measurement's variance after 0.5 s (measured: 1/14.9)."""
    rows, volts, states = _trajectory(400)
    rng = np.random.default_rng(0)
    c = SENSORS
    sd = np.array([c.current_noise, c.swash_speed_noise, c.angle_noise, c.pressure_noise, c.speed_noise])
    meas = states + sd * rng.standard_normal(states.shape)
    meas[:, State.MOTOR_SPEED] = np.round(meas[:, State.MOTOR_SPEED] / c.speed_quantum) * c.speed_quantum
    est = StateEstimator(TaskConfig(conditions=SENSORS), 1)
    out = np.empty_like(states)
    for k in range(states.shape[0]):
        v_prev = volts[k - 1 : k] if k else volts[:1]
        out[k] = est.observe(meas[k : k + 1], v_prev, rows, np.zeros(1))[0]
    w = State.MOTOR_SPEED
    var_meas = np.var(meas[100:, w] - states[100:, w])
    var_est = np.mean((out[100:, w] - states[100:, w]) ** 2)
    assert var_est < var_meas / 8.0, (var_est, var_meas)


def test_process_scale_follows_a_model_error_faster() -> None:
    """A row's ``process_scale`` widens its process noise: on a plant the filter's model has wrong (pump 200 rad/s
    believed, 230 true), the estimate's speed error over the first 0.2 s is smaller at 10x than at 1x, and a
    scale of 1 is the filter as it was (bit for bit against a second estimator)."""
    cfg = TaskConfig()
    true_rows = coefficient_rows(cfg.base_params, 230.0, 3.0e9)
    rows, volts, _ = _trajectory(60)
    x_op, _ = operating_point(rows, np.array([50.0]), np.array([0.0]))
    x = np.ascontiguousarray(x_op, dtype=np.float64).copy()
    states = np.empty((60, State.SIZE))
    for k in range(60):
        integrate_inplace(x, np.array([[volts[k], 0.0]]), true_rows, cfg.dt, cfg.substeps)
        states[k] = x[0]
    rng = np.random.default_rng(1)
    c = SENSORS
    sd = np.array([c.current_noise, c.swash_speed_noise, c.angle_noise, c.pressure_noise, c.speed_noise])
    meas = states + sd * rng.standard_normal(states.shape)
    errs, outs = {}, {}
    for name, scale in (("one", 1.0), ("default", None), ("wide", 10.0)):
        est = StateEstimator(TaskConfig(conditions=SENSORS), 1)
        out = np.empty_like(states)
        for k in range(60):
            if scale is not None:
                est.process_scale[:] = scale
            out[k] = est.observe(meas[k : k + 1], volts[max(k - 1, 0) : max(k, 1)], rows, np.zeros(1))[0]
        outs[name] = out
        errs[name] = float(np.sqrt(np.mean((out[:, State.MOTOR_SPEED] - states[:, State.MOTOR_SPEED]) ** 2)))
    np.testing.assert_array_equal(outs["one"], outs["default"])
    assert errs["wide"] < 0.7 * errs["one"], errs


def test_mpc_widens_the_filter_while_a_plant_moves_and_not_while_it_holds() -> None:
    """Under SENSORS the MPC gives its estimator ``MPCConfig.estimator_process_scale`` on the plants that do not
    hold a voltage, and 1 on those that hold (their plate stuck, the model exact)."""
    n = 2
    env = HydroSpeedVectorEnv(num_envs=n, domain_randomization=False, conditions=SENSORS)
    obs, _ = env.reset(seed=0)
    ctrl = mpc_adaptive(TaskConfig(conditions=SENSORS))
    scale = ctrl.tuning.estimator_process_scale
    assert scale > 1.0
    ctrl.predict(obs, episode_start=np.ones(n, dtype=bool))
    np.testing.assert_array_equal(ctrl.estimator.process_scale, [scale, scale])
    ctrl.frozen[:] = [True, False]
    obs, *_ = env.step(np.zeros((n, 1), dtype=np.float32))
    ctrl.predict(obs)
    assert ctrl.estimator.process_scale[1] == scale and ctrl.estimator.process_scale[0] == 1.0
    env.close()


@pytest.mark.parametrize(("factory", "bound"), [(tuned_pid_fc, 0.45), (lqi_adaptive, 0.41)])
def test_closed_loop_speed_estimate_under_sensors(factory, bound: float) -> None:
    """In the loop on 8 of ``noisy``'s plants (SENSORS), the estimate the cascade / the adaptive LQI act on misses
    the true motor speed by less than ``bound`` RMS after 1 s (the sensor by 1.26). Measured: 0.389 and 0.354;
    with their identifiers at the MPC's speed (``SLOW_IDENTIFIER`` 1) 0.494 and 0.447."""
    suite = build_suites(
        {"heldout": 1, "noisy": 8, "delayed": 1, "drift": 1, "sine": 1, "load": 1, "tracking": 1, "out_of_box": 1}
    )["noisy"]
    ctrl = factory(suite.controller_config, 0)
    est = ctrl.estimator
    observe = est.observe
    seen: list[np.ndarray] = []

    def spy(*args, **kwargs):
        out = observe(*args, **kwargs)
        seen.append(out[:, State.MOTOR_SPEED].copy())
        return out

    est.observe = spy
    series = run_suite(ctrl, suite)
    got = np.stack(seen)
    true = np.stack([s["motor_speed"][: got.shape[0]] for s in series], axis=1)
    late = series[0]["time"][: got.shape[0]] >= 1.0
    rms = float(np.sqrt(np.mean((got[late] - true[late]) ** 2)))
    assert rms < bound, rms


@pytest.mark.parametrize(
    ("factory", "most"), [(lqi_adaptive, 0), (tuned_pid_robust, 1), (tuned_pid_fc, 1)], ids=["lqi", "robust", "fc"]
)
def test_speed_deadband_stops_the_hunting_under_sensors(factory, most: int) -> None:
    """On 8 of ``noisy``'s plants the loops that ignore speed errors below ``SPEED_DEADBAND`` limit-cycle on at most
    ``most`` episodes (measured 0, 1, 1; without the dead band 4, 5 and 3 of 8: the estimate's wander walks the
    swashplate through stick-slip)."""
    suite = build_suites(
        {"heldout": 1, "noisy": 8, "delayed": 1, "drift": 1, "sine": 1, "load": 1, "tracking": 1, "out_of_box": 1}
    )["noisy"]
    rows, _ = score_suite(factory(suite.controller_config, 0), suite)
    flagged = sum(int(r["limit_cycle"]) for r in rows)
    assert flagged <= most, [round(r["final_peak_to_peak"], 2) for r in rows]
    assert max(r["rms_action_change"] for r in rows) < 0.05


def test_told_actuator_delay_predicts_the_state_the_action_meets() -> None:
    """Told of one step of actuator delay, the estimate at step j is the state at j + 1 (where the action given
    at j starts to act): the kernel carried through the action given at j - 1, exact on the true plant."""
    from hydro_gym.conditions import Conditions

    rows, volts, states = _trajectory(120)
    est = StateEstimator(TaskConfig(conditions=Conditions(actuator_delay=1)), 1)
    for j in range(states.shape[0] - 1):
        # the voltage applied from state j to j + 1 is volts[j + 1]: the action given at j - 1
        out = est.observe(states[j : j + 1], volts[j + 1 : j + 2], rows, np.zeros(1))
        np.testing.assert_allclose(out[0], states[j + 1], rtol=1e-12, atol=1e-9)
    assert est.delay.tolist() == [1]


@pytest.mark.parametrize("factory", [lqi_adaptive, tuned_pid_fc])
def test_stable_under_an_untold_two_step_delay(factory) -> None:
    """On ``delayed`` (one step of measurement and one of actuator delay, the controller told nothing) the
    estimator finds the two steps and the loop settles without a limit cycle (without it: ITAE 50-100)."""
    suite = build_suites(
        {"heldout": 1, "noisy": 1, "delayed": 4, "drift": 1, "sine": 1, "load": 1, "tracking": 1, "out_of_box": 1}
    )["delayed"]
    assert not suite.controller_config.conditions.active
    ctrl = factory(suite.controller_config, 0)
    rows, _ = score_suite(ctrl, suite)
    assert ctrl.estimator.delay.tolist() == [2, 2, 2, 2]
    assert [r["limit_cycle"] for r in rows] == [0.0] * 4
    assert max(r["itae"] for r in rows) < 2.0


#: sha256 (first 16 hex digits) of the actions of three seeded ideal episodes (v0, seeds 11-13), as the
#: controllers gave them before the estimator existed (the MPC's: with its lazy decisions, the code the estimator
#: was merged onto; checked equal on that branch); tuned_pid_robust's since its gains were tuned with the speed
#: dead band (0.9.0): the same cascade built with ``estimator=None`` gives the same digest
IDEAL_ACTIONS = {
    "mpc_adaptive": ("e2559e7bb70e8333", 80),
    "mpc_oracle": ("8e603555f13f04da", 80),
    "lqi_adaptive": ("19ee1ab0ed6f2af1", 200),
    "tuned_pid_robust": ("299cff4fd91da14d", 200),
    "tuned_pid_fc": ("a97667bb259dd6bf", 200),
}
FACTORIES = {
    "mpc_adaptive": mpc_adaptive,
    "mpc_oracle": mpc_oracle,
    "lqi_adaptive": lqi_adaptive,
    "tuned_pid_robust": tuned_pid_robust,
    "tuned_pid_fc": tuned_pid_fc,
}


@pytest.mark.parametrize("name", sorted(IDEAL_ACTIONS))
def test_ideal_actions_unchanged(name: str) -> None:
    """On an ideal drive every estimator-carrying baseline acts bit for bit as before the estimator."""
    digest, steps = IDEAL_ACTIONS[name]
    env = HydroSpeedVectorEnv(num_envs=3)
    try:
        series = rollout(env, FACTORIES[name](TaskConfig(), 0), seed=[11, 12, 13], max_steps=steps)
    finally:
        env.close()
    a = np.concatenate([s["action"] for s in series]).astype(np.float64)
    assert hashlib.sha256(a.tobytes()).hexdigest()[:16] == digest
