"""PID baselines: the PID core, the controller interface against the env, anti-windup, the tuner."""

from __future__ import annotations

import json
import math
import time

import numpy as np
import pytest

from baselines.paper import OpenLoop, PaperCascade, PaperInnerLoop, paper_controllers
from baselines.pid import PID, CascadeGains, CascadePID
from baselines.tune import GAINS_PATH, SCENARIOS, cascade_cost, load_tuned_gains, plant_rows, tune, write_json_atomic
from hydro_gym.controllers import evaluate, rollout
from hydro_gym.envs import make
from hydro_gym.envs.config import TaskConfig
from hydro_gym.envs.spec import OBS_SIZE
from hydro_gym.equilibrium import angle_feedforward
from hydro_gym.metrics import itae, step_response_metrics
from hydro_gym.params import PlantParams
from hydro_gym.simulate import simulate

ENV_KW = {"max_voltage": 24.0, "max_current": 3.0, "dt": 0.005, "domain_randomization": False, "episode_seconds": 1.0}
REST = [0.0] * 5
STEP80 = {"reference": 80.0, "initial_state": REST, "load_torque": 0.0}
#: the task the controllers are built for (the env of ENV_KW)
TASK = {"dt": ENV_KW["dt"], "max_voltage": ENV_KW["max_voltage"]}


@pytest.fixture(scope="module")
def env():
    e = make(**ENV_KW)
    yield e
    e.close()


# ---------------------------------------------------------------- the PID core


def test_pid_proportional_integral_and_limits():
    pid = PID(2.0, 10.0, dt=0.01, u_min=-5.0, u_max=5.0)
    assert pid.update(1.0)[0] == pytest.approx(2.0, abs=1e-12)  # I starts at 0
    assert pid.update(1.0)[0] == pytest.approx(2.0 + 0.1, abs=1e-12)  # I = ki e dt after one sample
    assert pid.update(100.0)[0] == 5.0  # clipped


def test_pid_derivative_on_measurement_has_no_setpoint_kick_and_is_filtered():
    pid = PID(0.0, 0.0, 1.0, dt=0.01, tf=0.0)
    pid.update(0.0, measurement=0.0)
    # A set-value step (error jumps, measurement does not): no derivative action at all.
    assert pid.update(5.0, measurement=0.0)[0] == 0.0
    # The measurement rises by 0.1 in one sample: D = -kd dy/dt = -10.
    assert pid.update(5.0, measurement=0.1)[0] == pytest.approx(-10.0, abs=1e-9)
    filt = PID(0.0, 0.0, 1.0, dt=0.01, tf=0.03)
    filt.update(0.0, measurement=0.0)
    # First-order filter: a = tf/(tf+dt) = 0.75, so only (1 - a) = 25 % of the raw derivative passes.
    assert filt.update(0.0, measurement=0.1)[0] == pytest.approx(-2.5, abs=1e-9)


def test_pid_batch_equals_scalars():
    kp, ki, kd = np.array([1.0, 2.0, 0.5]), np.array([0.0, 5.0, 20.0]), np.array([0.0, 0.01, 0.1])
    batch = PID(kp, ki, kd, dt=0.005, tf=0.01, u_min=-3.0, u_max=3.0)
    singles = [PID(kp[j], ki[j], kd[j], dt=0.005, tf=0.01, u_min=-3.0, u_max=3.0) for j in range(3)]
    rng = np.random.default_rng(0)
    for _ in range(200):
        e, y = rng.normal(size=3), rng.normal(size=3)
        out = batch.update(e, measurement=y)
        for j in range(3):
            assert out[j] == pytest.approx(singles[j].update(e[j], measurement=y[j])[0], abs=1e-12)


@pytest.mark.parametrize("mode", ["back_calculation", "conditional"])
def test_anti_windup_bounds_the_integrator(mode):
    # A constant error the saturated output cannot remove: without anti-windup I grows as ki e t.
    free = PID(1.0, 50.0, dt=0.01, u_min=-1.0, u_max=1.0, anti_windup="none")
    held = PID(1.0, 50.0, dt=0.01, u_min=-1.0, u_max=1.0, anti_windup=mode)
    for _ in range(1000):
        free.update(2.0)
        held.update(2.0)
    assert free.integral[0] == pytest.approx(50.0 * 2.0 * 0.01 * 1000, rel=1e-9)  # ki e dt per sample
    # Bounded by the limit (1) plus one sample of integration (ki e dt = 1): tolerance stated by the bound.
    assert abs(held.integral[0]) <= 1.0 + 1.0
    # And the output leaves saturation as soon as the error reverses (no wind-up delay).
    assert held.update(-2.0)[0] < 0.0
    assert free.update(-2.0)[0] == 1.0


# ---------------------------------------------------------------- interface against the env


class OnlyPredict:
    """Stands in for an SB3 model: predict and nothing else."""

    def predict(self, observation, state=None, episode_start=None, deterministic=False):
        return np.array([0.25], dtype=np.float32), state


def test_controllers_follow_the_protocol_and_run_through_the_env(env):
    tuned = CascadePID(load_tuned_gains(), **TASK)
    contenders = {**paper_controllers(**TASK), "tuned": tuned, "sb3_like": OnlyPredict()}
    n = int(round(ENV_KW["episode_seconds"] / ENV_KW["dt"]))
    for name, ctrl in contenders.items():
        series = rollout(env, ctrl, seed=1, options={"reference": 60.0, "initial_state": REST, "load_torque": 0.0})
        assert {len(v) for k, v in series.items() if k != "terminated"} == {n + 1}, name
        assert np.all(np.abs(series["action"]) <= 1.0), name
        assert np.allclose(series["voltage"][:-1], 24.0 * series["action"][:-1], atol=1e-4), name
        assert np.all(np.isfinite(series["motor_speed"])), name
    obs, _ = env.reset(seed=0, options={"reference": 60.0, "initial_state": REST, "load_torque": 0.0})
    action, state = CascadePID(**TASK).predict(obs)
    assert action.shape == (1,) and action.dtype == np.float32 and state is None
    # Batched observations give batched actions.
    batched, _ = CascadePID(**TASK).predict(np.stack([obs, obs, obs]))
    assert batched.shape == (3, 1)
    assert obs.shape == (OBS_SIZE,)


def test_open_loop_through_env_is_constant_and_evaluate_returns_metrics(env):
    series, metrics = evaluate(env, OpenLoop(10.0, **TASK), seed=0, options=STEP80)
    assert np.allclose(series["voltage"], 10.0, atol=1e-5)  # float32 action: 24 V x 2^-24 relative
    for key in ("itae", "overshoot_pct", "rise_time_s", "rms_voltage", "peak_current", "return"):
        assert key in metrics


def test_batched_plant_loop_matches_the_env():
    # The tuner's loop (simulate_closed_loop) and the env must agree: same sampling, limits, plant.
    # Differences come only from the float32 observation: tolerance 0.5 rad/s on an 80 rad/s step.
    kw = {**ENV_KW, "episode_seconds": 1.0}
    env = make(**kw)
    gains = load_tuned_gains()
    series = rollout(env, CascadePID(gains, **TASK), seed=0, options=STEP80)
    env.close()
    params = PlantParams(max_current_a=3.0)
    sim = simulate(CascadePID(gains, **TASK), 0.0, 1.0, params, reference=80.0, max_voltage=24.0)
    assert np.max(np.abs(sim["motor_speed"][:, 0] - series["motor_speed"])) < 0.5


# ---------------------------------------------------------------- anti-windup through the env


def test_cascade_integrators_stay_bounded_with_the_angle_on_the_stop():
    # An unreachable set value (200 rad/s; 110 rad/s at full stroke) and an angle limit beyond the
    # stop (1 rad): the plate sits on the 15 deg stop with a persistent inner error.
    env = make(**{**ENV_KW, "episode_seconds": 2.0})
    gains = CascadeGains(speed_kp=0.01, speed_ki=1.0, angle_kp=20.0, angle_ki=200.0, angle_kd=0.0)
    ctrl = CascadePID(gains, **TASK, angle_limit=1.0, voltage_feedforward=False)
    ctrl.reset()
    obs, _ = env.reset(seed=0, options={"reference": 200.0, "initial_state": REST, "load_torque": 0.0})
    peak_inner = peak_outer = 0.0
    angles = []
    for _ in range(400):
        action, _ = ctrl.predict(obs)
        obs, _, _, _, info = env.step(action)
        angles.append(info["swash_angle"])
        peak_inner = max(peak_inner, abs(float(ctrl.angle_pid.integral[0])))
        peak_outer = max(peak_outer, abs(float(ctrl.speed_pid.integral[0])))
    env.close()
    assert np.all(np.array(angles[-200:]) == pytest.approx(math.radians(15.0), abs=1e-9))
    # Without anti-windup the inner integrator would reach ki (1 - 0.26) t = 200 x 0.74 x 2 = 296 V.
    assert peak_inner <= 24.0 + 200.0 * 1.0 * 0.005  # the limit plus one sample of integration
    assert peak_outer <= 1.0 + 1.0 * 200.0 * 0.005 + 1e-9


def test_paper_inner_pi_winds_up_in_the_paper_setup():
    # Fig 12's PI with no voltage limit: the current grows by KI (10 - 0.2618)/R = 2.02 A/s.
    run = simulate(PaperInnerLoop(10.0, 1.0, dt=1e-3, max_voltage=math.inf), 0.0, 4.0, PlantParams(), dt=1e-3)
    i = run["current"][:, 0]
    t = run["time"]
    slope = np.polyfit(t[t > 2.0], i[t > 2.0], 1)[0]
    assert slope == pytest.approx((10.0 - math.radians(15.0)) / 4.83, rel=1e-3)


# ---------------------------------------------------------------- the tuned gains and the tuner


def test_tuned_cascade_beats_the_paper_cascade_on_itae_and_overshoot():
    env = make(**{**ENV_KW, "episode_seconds": 3.0})
    opts = {"reference": 80.0, "load_torque": 0.0, "initial_state": REST}
    _, tuned = evaluate(env, CascadePID(load_tuned_gains(), **TASK), seed=0, options=opts)
    _, paper = evaluate(env, PaperCascade(**TASK), seed=0, options=opts)
    env.close()
    assert tuned["itae"] < paper["itae"]
    assert tuned["overshoot_pct"] < paper["overshoot_pct"]


def test_feedforward_angle_is_the_steady_state():
    p = PlantParams()
    theta = float(angle_feedforward(p, 80.0))
    pressure = (p.motor_damping_nm_s_per_rad * 80.0 + p.motor_friction_nm) / p.motor_displacement_m3_per_rad
    flow = p.motor_displacement_m3_per_rad * 80.0 + p.total_leakage * pressure
    assert math.tan(theta) * p.flow_coefficient == pytest.approx(flow, rel=1e-12)


def test_tuner_cost_matches_the_metrics_module():
    names, rows = plant_rows("nominal")
    gains = load_tuned_gains()
    cost, itae_a, over = cascade_cost(CascadeGains(**gains.to_arrays()), 1, rows, return_parts=True)
    # Re-run the first scenario's first step and score it with hydro_gym.metrics: equal to 1e-9 relative.
    r1, r2, _ = SCENARIOS[0]
    run = simulate(
        CascadePID(gains, **TASK),
        0.0,
        3.0,
        PlantParams(max_current_a=3.0),
        reference=lambda t: r1 if t < 1.5 - 1e-9 else r2,
        max_voltage=24.0,
    )
    t, w = run["time"], run["motor_speed"][:, 0]
    m = t <= 1.5 + 1e-9
    assert itae_a[0, 0, 0, 0] * r1 == pytest.approx(itae(t[m], r1 - w[m]), rel=1e-9)
    ref = step_response_metrics(t, w, r1, t_end=1.5)
    assert over[0, 0, 0, 0] == pytest.approx(ref["overshoot_pct"], rel=1e-9, abs=1e-12)
    assert cost.shape == (1,) and np.isfinite(cost[0])


def test_tuner_tiny_budget(tmp_path):
    t0 = time.perf_counter()
    record = tune(plants="nominal", popsize=2, maxiter=1, seed=3, verbose=False)
    elapsed = time.perf_counter() - t0
    assert record["candidates_evaluated"] == 2 * 2 * 8  # (maxiter + 1) generations x popsize x 8 values
    assert np.isfinite(record["cost_s2"]) and record["cost_s2"] < 1e3
    path = tmp_path / "gains.json"
    write_json_atomic(record, path)
    assert load_tuned_gains(path) == CascadeGains.from_dict(record["gains"])
    again = tune(plants="nominal", popsize=2, maxiter=1, seed=3, verbose=False)
    assert again["gains"] == record["gains"]  # reproducible from the seed
    assert elapsed < 60.0


def test_gains_file_exists_and_is_complete():
    gains = load_tuned_gains(GAINS_PATH)
    assert all(np.isfinite(v) and v >= 0.0 for v in gains.to_dict().values())


def test_friction_compensation_adds_the_breakaway_voltage_only_while_stuck():
    # E = E_pid + fraction R Tc_sw/Kt clip(e_theta / band, -1, 1) when |w_sw| < 1e-3, else E_pid exactly
    p = PlantParams()
    gains = load_tuned_gains()
    th = float(angle_feedforward(p, 60.0))
    sig = {  # at the set value, the plate 5 mrad short of / past its angle: a small, unsaturated correction
        "reference": np.array([60.0, 60.0, 60.0]),
        "motor_speed": np.array([60.0, 60.0, 60.0]),
        "swash_angle": np.array([th - 5e-3, th + 5e-3, th - 5e-3]),
        "swash_speed": np.array([0.0, 0.0, 0.5]),  # stuck, stuck, moving
        "pressure": np.array([2e6, 2e6, 2e6]),
    }
    base = CascadePID(CascadeGains(**{k: np.repeat(v, 3) for k, v in gains.to_arrays().items()}), **TASK)
    fc = CascadePID(
        CascadeGains(**{k: np.repeat(v, 3) for k, v in gains.to_arrays().items()}),
        **TASK,
        friction_compensation=1.0,
        friction_band=1e-3,
    )
    e0, e1 = base.voltage(sig), fc.voltage(sig)
    breakaway = p.resistance_ohm * p.shaft_coulomb / p.torque_constant_nm_per_a
    assert breakaway == pytest.approx(0.766, abs=1e-3)  # the +-0.77 V stick band of the issue
    diff = e1 - e0
    assert np.all(np.abs(e0) < 20.0)  # no saturation: the difference is the compensation itself
    assert diff[0] == pytest.approx(breakaway, rel=1e-9) and diff[1] == pytest.approx(-breakaway, rel=1e-9)
    assert diff[2] == 0.0  # a moving plate gets no relay term
    with pytest.raises(ValueError, match="friction_compensation"):
        CascadePID(gains, **TASK, friction_compensation=-1.0)


def test_tuned_controller_files_carry_their_options():
    from baselines.tune import load_tuned_controller

    fc = load_tuned_controller(GAINS_PATH.with_name("tuned_gains_fc.json"), **TASK)
    plain = load_tuned_controller(GAINS_PATH.with_name("tuned_gains_robust.json"), **TASK)
    assert fc.friction_voltage > 0.7 and plain.friction_voltage == 0.0
    assert plain.speed_deadband == 1.25 and fc.speed_deadband == 0.0


def test_speed_deadband_reaches_every_construction_of_the_robust_cascade():
    """The tuned dead band is the record's: the tuner's loader, the report's factory, the registry and a residual
    base all build it; under declared noise it stays at least the estimator's; an old residual record (gains
    without a dead band) builds the cascade it was trained on, without one."""
    from agents.residual import make_base, wrapper_kwargs
    from baselines.registry import BASELINES, make
    from baselines.tune import tuned_pid_robust
    from hydro_gym.envs.config import SENSORS

    cfg = TaskConfig()
    record = json.loads(GAINS_PATH.with_name("tuned_gains_robust.json").read_text())
    assert record["speed_deadband_rad_s"] == 1.25 and BASELINES["tuned_pid_robust"].speed_deadband() == 1.25
    assert tuned_pid_robust(cfg).speed_deadband == 1.25 and make("tuned_pid_robust", cfg).speed_deadband == 1.25
    assert make_base("tuned_pid_robust").speed_deadband == 1.25
    assert make("tuned_pid_fc", cfg).speed_deadband == 0.0
    noisy = TaskConfig(conditions=SENSORS)
    assert make("tuned_pid_fc", noisy).speed_deadband == 1.0 and make("tuned_pid_robust", noisy).speed_deadband == 1.25
    old = {"base": "tuned_pid_robust", "scale": 0.3, "gains": record["gains"], "friction_compensation": 0.0}
    kw = wrapper_kwargs(old)
    assert kw["speed_deadband"] == 0.0 and kw["reference_jump_rate"] == 0.0  # both as before 0.9.0
    assert (
        make_base(
            kw["base"], kw["gains"], kw["friction_compensation"], speed_deadband=kw["speed_deadband"]
        ).speed_deadband
        == 0.0
    )
    assert wrapper_kwargs({"base": "tuned_pid_robust", "scale": 0.3})["speed_deadband"] is None


def test_tuner_runs_the_cascade_with_its_dead_band():
    """The tuner's cost is the dead-banded cascade's: a dead band wider than the steps' errors changes it."""
    names, rows = plant_rows("nominal")
    gains = load_tuned_gains(GAINS_PATH.with_name("tuned_gains_robust.json"))
    g = CascadeGains(**gains.to_arrays())
    plain = cascade_cost(g, 1, rows, SCENARIOS[:2])
    banded = cascade_cost(g, 1, rows, SCENARIOS[:2], speed_deadband=1.25)
    wide = cascade_cost(g, 1, rows, SCENARIOS[:2], speed_deadband=5.0)
    assert plain[0] != banded[0] and wide[0] > banded[0]


def test_the_robust_cascade_does_not_hunt_under_the_untold_delay():
    """On six design plants of ``delayed`` (two untold steps of loop delay) the shipped robust cascade settles
    without a limit cycle; the same gains without their dead band hunt around the stick band on most of them."""
    from hydro_gym.benchmark.scoring import run_suite
    from hydro_gym.benchmark.suites import build_suites
    from hydro_gym.metrics import limit_cycle
    from report.design_eval import DESIGN_SEED

    sizes = dict.fromkeys(("heldout", "load", "noisy", "tracking", "out_of_box", "sine", "real_drive", "drift"), 0)
    suite = build_suites({**sizes, "delayed": 6}, heldout_seed=DESIGN_SEED)["delayed"]
    gains = load_tuned_gains(GAINS_PATH.with_name("tuned_gains_robust.json"))
    flags = {}
    for db in (1.25, 0.0):
        ctrl = CascadePID.for_env(suite.controller_config, gains, speed_deadband=db)
        flags[db] = [
            limit_cycle(x["time"], x["motor_speed"], x["reference"])["limit_cycle"] for x in run_suite(ctrl, suite)
        ]
    assert flags[1.25] == [0.0] * 6
    assert sum(flags[0.0]) >= 4


def test_the_set_value_prefilter_lags_jumps_and_passes_trajectories():
    """A step through the prefilter is the first-order lag from the measured output (to rounding); a ramp slower
    than the jump threshold passes as it is, also with a step on top of it (only the step is lagged); ``reset``
    restarts the masked rows only; ``jump`` 0 is the plain lag of every change."""
    from baselines.pid import SetValuePrefilter

    g, jump = 0.1, 5.0
    f = SetValuePrefilter(g, jump)
    lag, y0 = 3.0, 3.0
    for k in range(30):
        r = 0.0 if k < 10 else 60.0
        got = f(np.array([r]), np.array([y0]))
        lag = lag + g * (r - lag)
        assert got[0] == pytest.approx(lag, rel=1e-12, abs=1e-12), k
    ramp = SetValuePrefilter(g, jump)
    for k in range(40):
        r = 20.0 + 0.5 * k + (30.0 if k >= 20 else 0.0)  # 100 rad/s^2 at 5 ms, and a 30 rad/s step at k = 20
        got = ramp(np.array([r]), np.array([20.0]))[0]
        step_left = 30.5 * (1.0 - g) ** (k - 19) if k >= 20 else 0.0  # the jump's step, its ramp's 0.5 included
        assert got == pytest.approx(r - step_left, abs=1e-12), k
    plain = SetValuePrefilter(g, 0.0)
    out = [plain(np.array([20.0 + 0.5 * k]), np.array([20.0]))[0] for k in range(40)]
    assert 20.0 + 0.5 * 39 - out[-1] > 4.0  # the plain lag trails a ramp by about tau times its rate
    two = SetValuePrefilter(g, jump)
    two(np.array([50.0, 50.0]), np.array([0.0, 0.0]))
    two.reset(np.array([True, False]))
    got = two(np.array([50.0, 50.0]), np.array([10.0, 10.0]))
    assert got[0] == pytest.approx(10.0 + g * 40.0) and got[1] == pytest.approx(50.0 - 50.0 * (1.0 - g) ** 2)
    with pytest.raises(ValueError, match="jump"):
        SetValuePrefilter(g, -1.0)


def test_the_cascade_follows_a_sine_it_would_trail_behind_a_plain_prefilter():
    """On three design sine episodes the box-tuned cascade with the jump-only prefilter has less than half the
    ITAE it has with a lag on the whole set value (``prefilter.jump = 0``)."""
    from hydro_gym.benchmark.scoring import run_suite, score
    from hydro_gym.benchmark.suites import build_suites
    from report.design_eval import DESIGN_SINE_SEED
    from report.registry import load_controller

    sizes = dict.fromkeys(("heldout", "load", "tracking", "out_of_box", "noisy", "delayed", "drift", "real_drive"), 0)
    suite = build_suites({**sizes, "sine": 3}, sine_seed=DESIGN_SINE_SEED)["sine"]
    itae = {}
    for jump0 in (False, True):
        ctrl = load_controller("tuned_pid_fc", 0, suite.controller_config)
        if jump0:
            ctrl.prefilter.jump = 0.0
        itae[jump0] = np.mean([score(x, suite, i)["itae"] for i, x in enumerate(run_suite(ctrl, suite))])
    assert itae[False] < 0.5 * itae[True]


def test_a_shipped_residual_agent_keeps_the_base_it_trained_on():
    """The shipped hybrid's record predates the jump-only prefilter: its LQI base lags every set-value change."""
    from report.registry import load_controller

    ctrl = load_controller("ppo_residual_trim", 0, TaskConfig())
    bases = [c for c in (getattr(ctrl, "base", None), getattr(getattr(ctrl, "inner", None), "base", None)) if c]
    found = [b for b in bases if hasattr(b, "prefilter")]
    assert found and all(b.prefilter.jump == 0.0 for b in found)
