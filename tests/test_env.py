"""HydroSpeed-v0 single env: API contract, determinism, errors, draws, reward, rendering, PPO smoke."""

from __future__ import annotations

import math
import pickle
import subprocess
import sys
import warnings
from dataclasses import replace
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest

import hydro_gym
from hydro_gym.dynamics import Coef, coefficient_rows, coefficients, derivatives
from hydro_gym.envs import HydroSpeedEnv, HydroSpeedVectorEnv
from hydro_gym.envs.config import TaskConfig
from hydro_gym.envs.core import INFO_KEYS
from hydro_gym.envs.reward import reward
from hydro_gym.envs.spec import OBS_BOUND, OBS_SIZE, SPEED_SCALE, Obs, decode, observed_state
from hydro_gym.equilibrium import on_stop, operating_point
from hydro_gym.params import PlantParams

REPO = Path(__file__).resolve().parents[1]


def rollout(env: gym.Env, seed: int, steps: int, action_seed: int = 1, options: dict | None = None):
    rng = np.random.default_rng(action_seed)
    obs, info = env.reset(seed=seed, options=options)
    out = [(obs, 0.0, False, False, info)]
    for _ in range(steps):
        out.append(env.step(rng.uniform(-1.2, 1.2, 1).astype(np.float32)))
    return out


def assert_same(a, b):
    assert len(a) == len(b)
    for (o1, r1, te1, tr1, i1), (o2, r2, te2, tr2, i2) in zip(a, b, strict=True):
        np.testing.assert_array_equal(o1, o2)  # bit-identical: tolerance 0
        assert r1 == r2 and te1 == te2 and tr1 == tr2
        assert i1 == i2


# ---------------------------------------------------------------- API and checkers
@pytest.mark.parametrize("render_mode", [None, "rgb_array"])
def test_gymnasium_check_env_zero_warnings(render_mode):
    from gymnasium.utils.env_checker import check_env

    env = gym.make("HydroSpeed-v0", render_mode=render_mode)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        check_env(env.unwrapped, skip_render_check=render_mode is None)


def test_sb3_check_env_zero_warnings():
    from stable_baselines3.common.env_checker import check_env

    with warnings.catch_warnings():
        warnings.simplefilter("error")
        check_env(gym.make("HydroSpeed-v1"), warn=True)
        check_env(HydroSpeedEnv(domain_randomization=False), warn=True)
    # v0 stays registered unchanged; Gymnasium's only remark is its standard one on an older version
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        check_env(gym.make("HydroSpeed-v0"), warn=True)
    assert [str(w.message) for w in caught if "out of date" not in str(w.message)] == []
    assert any("upgrading to version `v1`" in str(w.message) for w in caught)


def test_registration_without_import():
    code = "import gymnasium; e = gymnasium.make('hydro_gym:HydroSpeed-v0'); print(type(e.unwrapped).__name__)"
    out = subprocess.run([sys.executable, "-c", code], cwd=REPO, capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "HydroSpeedEnv"


def test_spec_and_spaces():
    env = gym.make("HydroSpeed-v0")
    # no registered TimeLimit: the env truncates on its own clock (400 steps of 5 ms by default)
    assert env.spec.max_episode_steps is None and env.unwrapped.max_episode_steps == 400
    assert env.action_space == gym.spaces.Box(-1.0, 1.0, (1,), np.float32)
    assert env.observation_space == gym.spaces.Box(-OBS_BOUND, OBS_BOUND, (OBS_SIZE,), np.float32)


@pytest.mark.parametrize("kwargs, steps", [({}, 400), ({"episode_seconds": 4.0}, 800), ({"dt": 0.0033}, 607)])
def test_every_make_path_truncates_on_the_env_clock(kwargs, steps):
    # gymnasium.make and all three make_vec modes: ceil(episode_seconds / dt) steps, never a stale 400
    kw = {"domain_randomization": False, **kwargs}
    env = gym.make("HydroSpeed-v0", **kw)
    env.reset(seed=0)
    flags = [env.step(np.zeros(1, np.float32))[3] for _ in range(steps)]
    assert flags[-1] and not any(flags[:-1])
    for mode in ("sync", "async", "vector_entry_point"):
        venv = gym.make_vec("HydroSpeed-v0", num_envs=2, vectorization_mode=mode, **kw)
        venv.reset(seed=0)
        trunc = [bool(venv.step(np.zeros((2, 1), np.float32))[3][0]) for _ in range(steps)]
        venv.close()
        assert trunc[-1] and not any(trunc[:-1]), mode
    assert hydro_gym.make(**kw).unwrapped.max_episode_steps == steps  # the plain alias


def test_truncation_on_own_clock_and_dt_substeps():
    env = HydroSpeedEnv(dt=0.004, episode_seconds=0.1)
    assert env.config.substeps == 4 and env.config.n_steps == 25
    env.reset(seed=3)
    flags = [env.step(np.zeros(1, np.float32))[3] for _ in range(25)]
    assert flags == [False] * 24 + [True]
    assert TaskConfig(dt=0.01).substeps == 8  # ceil(10 ms / 1.25 ms)
    assert TaskConfig(dt=0.001).substeps == 1


def test_step_before_reset_raises():
    with pytest.raises(gym.error.ResetNeeded):
        HydroSpeedEnv().step(np.zeros(1, np.float32))


# ---------------------------------------------------------------- determinism and pickling
def test_seeded_rollout_bit_identical_across_envs():
    a = rollout(gym.make("HydroSpeed-v0"), seed=42, steps=450)  # crosses one truncation
    b = rollout(gym.make("HydroSpeed-v0"), seed=42, steps=450)
    assert_same(a, b)
    c = rollout(gym.make("HydroSpeed-v0"), seed=43, steps=5)
    assert c[0][4]["pump_speed"] != a[0][4]["pump_speed"]


@pytest.mark.parametrize("wrapped", [False, True])
def test_pickle_mid_episode_continues_identically(wrapped):
    env = gym.make("HydroSpeed-v0") if wrapped else HydroSpeedEnv()
    env.reset(seed=7)
    rng = np.random.default_rng(0)
    for _ in range(123):
        env.step(rng.uniform(-1, 1, 1).astype(np.float32))
    clone = pickle.loads(pickle.dumps(env))
    actions = rng.uniform(-1, 1, (400, 1)).astype(np.float32)
    for a in actions:
        s1, s2 = env.step(a), clone.step(a)
        assert_same([s1], [s2])
        if s1[3]:
            (o1, i1), (o2, i2) = env.reset(), clone.reset()  # the RNG state was pickled too
            np.testing.assert_array_equal(o1, o2)
            assert i1 == i2


# ---------------------------------------------------------------- actions
def test_clipped_actions_equal_the_bound():
    env_a, env_b = HydroSpeedEnv(max_voltage=10.0), HydroSpeedEnv(max_voltage=10.0)
    env_a.reset(seed=5)
    env_b.reset(seed=5)
    for big, bound in [(3.0, 1.0), (-7.5, -1.0), (1e30, 1.0)]:
        sa = env_a.step(np.array([big], np.float32))
        sb = env_b.step(np.array([bound], np.float32))
        assert sa[4]["voltage"] == 10.0 * bound  # exact
        assert sa[0][Obs.PREV_ACTION] == bound
        assert_same([sa], [sb])


@pytest.mark.parametrize("bad", [np.nan, np.inf, -np.inf])
def test_non_finite_actions_raise(bad):
    env = HydroSpeedEnv()
    env.reset(seed=0)
    with pytest.raises(ValueError, match="finite"):
        env.step(np.array([bad], np.float32))


@pytest.mark.parametrize("bad", [np.zeros(2), np.zeros((1, 2)), np.zeros((2, 1)), np.zeros(0), np.zeros((1, 1, 1))])
def test_wrong_shape_actions_raise(bad):
    env = HydroSpeedEnv()
    env.reset(seed=0)
    with pytest.raises(ValueError, match="shape"):
        env.step(bad)


def test_scalar_list_and_array_actions_give_identical_steps():
    # a float, a list and a (1, 1) array are the same action: the same observation, reward and info bits
    outs = []
    for action in (0.5, [0.5], np.array([[0.5]]), np.array([0.5], np.float32)):
        env = HydroSpeedEnv()
        env.reset(seed=0)
        outs.append([env.step(action) for _ in range(5)])
    for other in outs[1:]:
        for (o1, r1, te1, tr1, i1), (o2, r2, te2, tr2, i2) in zip(outs[0], other, strict=True):
            np.testing.assert_array_equal(o1, o2)
            assert r1 == r2 and te1 == te2 and tr1 == tr2 and i1 == i2
    assert outs[0][-1][4]["voltage"] == 12.0  # 0.5 x 24 V was applied


# ---------------------------------------------------------------- keywords and options
@pytest.mark.parametrize(
    "kwargs, match",
    [
        ({"dt": 0.0}, "dt"),
        ({"dt": -1e-3}, "dt"),
        ({"dt": math.nan}, "dt"),
        ({"episode_seconds": 0.0}, "episode_seconds"),
        ({"episode_seconds": 0.001, "dt": 0.005}, "episode_seconds"),
        ({"max_voltage": -24.0}, "max_voltage"),
        ({"max_current": 0.0}, "max_current"),
        ({"pump_speed_range": (-150.0, 250.0)}, "pump_speed_range"),
        ({"pump_speed_range": (250.0, 150.0)}, "pump_speed_range"),
        ({"bulk_modulus_range": (1e9,)}, "bulk_modulus_range"),
        ({"bulk_modulus_range": (0.0, 1e9)}, "bulk_modulus_range"),
        ({"reference_range": (-1.0, 50.0)}, "reference_range"),
        ({"pump_speed": -3.0}, "pump_speed"),
        ({"bulk_modulus": math.inf}, "bulk_modulus"),
        ({"params": {"pump_speed_rad_s": 1.0}}, "params"),
        ({"moving_start_prob": 1.5}, "moving_start_prob"),
        ({"load_prob": -0.1}, "load_prob"),
        ({"max_load_torque": -5.0}, "max_load_torque"),
        ({"w_error": -1.0}, "w_error"),
        ({"w_action": math.nan}, "w_action"),
        ({"domain_randomization": "yes"}, "domain_randomization"),
        ({"render_mode": "ansi"}, "render_mode"),
    ],
)
def test_bad_keywords_raise_value_error(kwargs, match):
    with pytest.raises(ValueError, match=match):
        HydroSpeedEnv(**kwargs)
    with pytest.raises(ValueError, match=match), warnings.catch_warnings():
        warnings.simplefilter("ignore")  # gymnasium.make itself warns about an unknown render_mode first
        gym.make("HydroSpeed-v0", **kwargs)


def test_unknown_keyword_raises():
    with pytest.raises(ValueError, match="no_such_keyword"):
        HydroSpeedEnv(no_such_keyword=1)
    with pytest.raises(ValueError, match="no_such_keyword"):
        TaskConfig.from_kwargs({"no_such_keyword": 1})


@pytest.mark.parametrize(
    "options, match",
    [
        ({"refrence": 50.0}, "unknown reset option"),
        ({"reference": math.nan}, "reference"),
        ({"reference": "fast"}, "reference"),
        ({"load_torque": math.inf}, "load_torque"),
        ({"initial_state": [0.0, 0.0, 0.0]}, "initial_state"),
        ({"initial_state": [0.0, 0.0, 0.0, math.nan, 0.0]}, "initial_state"),
        ({"pump_speed": 0.0}, "pump_speed"),
        ({"bulk_modulus": -1e9}, "bulk_modulus"),
        ({"reference": lambda t: math.nan}, "reference"),
    ],
)
def test_bad_reset_options_raise(options, match):
    with pytest.raises(ValueError, match=match):
        HydroSpeedEnv().reset(seed=0, options=options)


def test_constant_options_fix_the_episode():
    env = HydroSpeedEnv()
    x0 = [0.1, 0.0, 0.05, 1.0e6, 30.0]
    obs, info = env.reset(
        seed=0,
        options={"reference": -40.0, "load_torque": 2.5, "initial_state": x0, "pump_speed": 250.0, "bulk_modulus": 5e9},
    )
    assert [info[k] for k in ("current", "swash_speed", "swash_angle", "pressure", "motor_speed")] == x0
    assert (info["reference"], info["load_torque"], info["pump_speed"], info["bulk_modulus"]) == (
        -40.0,
        2.5,
        250.0,
        5e9,
    )
    assert obs[Obs.PREV_ACTION] == 0.0 and obs[Obs.ERROR_INTEGRAL] == 0.0
    for _ in range(400):
        _, _, _, _, info = env.step(np.array([0.2], np.float32))
        assert (info["reference"], info["load_torque"]) == (-40.0, 2.5)


def test_callable_options_are_profiles():
    env = HydroSpeedEnv(dt=0.01)
    env.reset(seed=0, options={"reference": lambda t: 10.0 + 100.0 * t, "load_torque": lambda t: -t})
    for k in range(1, 30):
        _, _, _, _, info = env.step(np.zeros(1, np.float32))
        t = k * 0.01
        assert info["reference"] == pytest.approx(10.0 + 100.0 * t, rel=1e-12)
        assert info["load_torque"] == pytest.approx(-t, rel=1e-12)  # the load from info["time"] on


# ---------------------------------------------------------------- randomisation and starts
def test_domain_randomisation_draws_cover_ranges():
    env = HydroSpeedEnv()
    infos = [env.reset(seed=s)[1] for s in range(300)]
    ps = np.array([i["pump_speed"] for i in infos])
    beta = np.array([i["bulk_modulus"] for i in infos])
    assert ps.min() >= 150.0 and ps.max() <= 250.0 and ps.max() - ps.min() > 90.0  # 300 uniform draws
    assert beta.min() >= 1e9 and beta.max() <= 5e9 and beta.max() - beta.min() > 3.6e9
    refs = np.array([i["reference"] for i in infos])
    assert (np.abs(refs) >= 20.0).all() and (np.abs(refs) <= 80.0).all()
    assert 0.35 < (refs > 0).mean() < 0.65  # both directions, binomial(300, 0.5) within ~5 sigma
    moving = np.array([i["motor_speed"] != 0.0 for i in infos])
    assert 0.15 < moving.mean() < 0.45  # moving_start_prob = 0.3


def test_nominal_and_fixed_plants():
    nominal = PlantParams()
    info = HydroSpeedEnv(domain_randomization=False).reset(seed=1)[1]
    assert (info["pump_speed"], info["bulk_modulus"]) == (nominal.pump_speed_rad_s, nominal.bulk_modulus_pa)
    info = HydroSpeedEnv(pump_speed=250.0, bulk_modulus=5e9).reset(seed=1)[1]
    assert (info["pump_speed"], info["bulk_modulus"]) == (250.0, 5e9)
    base = replace(nominal, motor_friction_nm=1.0)
    env = HydroSpeedEnv(params=base, domain_randomization=False, max_current=2.0)
    env.reset(seed=0)
    assert env._task.p[0, Coef.TMC] == 1.0  # the base's motor friction
    assert env._task.p[0, Coef.I_MAX] == 2.0  # max_current


def test_param_rows_equal_dataclass_replace():
    cfg = TaskConfig()
    ps, beta = np.array([150.0, 200.0, 250.0]), np.array([1e9, 3e9, 5e9])
    rows = coefficient_rows(cfg.base_params, ps, beta)
    for k in range(3):
        ref = coefficients(replace(cfg.base_params, pump_speed_rad_s=ps[k], bulk_modulus_pa=beta[k]))
        np.testing.assert_allclose(rows[k], ref, rtol=1e-14, atol=0)


def test_default_references_are_reachable():
    """The slowest default plant holds more than the largest default reference at full stroke, loaded."""
    cfg = TaskConfig()
    slowest = replace(cfg.base_params, pump_speed_rad_s=cfg.pump_speed_range[0])
    for load in (5.0, 0.0, -5.0):
        w = on_stop(slowest, cfg.max_voltage, load)[4]
        assert w > cfg.reference_range[1] + 9.0  # 89.3 rad/s under 5 N m against 80 rad/s
        assert w == pytest.approx(89.3, abs=1.2)


def test_max_current_bounds_the_current():
    env = HydroSpeedEnv(max_current=1.5, domain_randomization=False)
    env.reset(seed=0, options={"reference": 80.0})
    for k in range(200):
        _, _, _, _, info = env.step(np.array([1.0 if (k // 20) % 2 == 0 else -1.0], np.float32))
        assert abs(info["current"]) <= 1.5 + 1e-12


def test_settled_start_is_an_equilibrium():
    cfg = TaskConfig()
    rng = np.random.default_rng(0)
    n = 200
    rows = coefficient_rows(cfg.base_params, rng.uniform(150, 250, n), rng.uniform(1e9, 5e9, n))
    speed = rng.choice([-1.0, 1.0], n) * rng.uniform(20, 80, n)
    load = rng.uniform(-5, 5, n)
    x, e = operating_point(rows, speed, load)
    dx = derivatives(x, np.stack([e, load], axis=1), rows)
    # residuals relative to each state's scale: A/s, rad/s^2, rad/s, Pa/s, rad/s^2
    assert np.abs(dx).max(axis=0) == pytest.approx(np.zeros(5), abs=1e-6)
    assert (np.abs(x[:, 2]) < rows[:, Coef.THETA_MAX]).all()  # inside the stop: a genuine mid-stroke hold
    env = HydroSpeedEnv(moving_start_prob=1.0)
    obs, info = env.reset(seed=11)
    assert 20.0 <= abs(info["motor_speed"]) <= 80.0
    assert info["voltage"] == pytest.approx(obs[Obs.PREV_ACTION] * 24.0, rel=1e-6)  # float32 obs
    held = env.step(np.array([info["voltage"] / 24.0], np.float32))[4]
    assert held["motor_speed"] == pytest.approx(info["motor_speed"], rel=1e-5)  # float32 action rounding


def test_reference_change_and_load_pulse_draws():
    T = 2.0
    env = HydroSpeedEnv(reference_change_prob=1.0, load_prob=1.0, dt=0.01)
    for seed in range(20):
        _, info = env.reset(seed=seed)
        refs, loads, times = [info["reference"]], [], []
        for _ in range(200):
            _, _, _, _, info = env.step(np.zeros(1, np.float32))
            refs.append(info["reference"])
            loads.append(info["load_torque"])
            times.append(info["time"])  # the load from this time on
        refs, loads, times = np.array(refs), np.array(loads), np.array(times)
        k = np.flatnonzero(np.diff(refs) != 0.0)
        assert len(k) <= 1  # one change (a redraw may repeat the sign and magnitude only by chance)
        if len(k):
            assert 0.3 * T - 0.01 <= k[0] * 0.01 + 0.01 <= 0.7 * T + 0.01
        on = np.flatnonzero(loads != 0.0)
        assert len(on) > 0 and (np.diff(on) == 1).all()  # one rectangular pulse
        assert 0.2 * T - 0.01 <= times[on[0]] <= 0.6 * T + 0.01
        assert 0.1 * T - 0.02 <= len(on) * 0.01 <= 0.3 * T + 0.02
        assert 1.0 - 1e-12 <= abs(loads[on[0]]) <= 5.0 and np.all(loads[on] == loads[on[0]])


# ---------------------------------------------------------------- observation, info, reward
def test_info_and_observation_agree():
    env = HydroSpeedEnv()
    obs, info = env.reset(seed=2)
    rng = np.random.default_rng(2)
    for _ in range(400):
        obs, r, _, _, info = env.step(rng.uniform(-1, 1, 1).astype(np.float32))
        assert set(info) == set(INFO_KEYS)
        assert obs.dtype == np.float32 and obs.shape == (OBS_SIZE,)
        d = decode(obs)
        for key in ("motor_speed", "swash_angle", "swash_speed", "pressure", "current", "reference"):
            if abs(obs[OBS_NAMES_IDX[key]]) < OBS_BOUND:  # not clipped
                assert d[key] == pytest.approx(info[key], rel=1e-6, abs=1e-6)  # float32 rounding
        assert d["error"] == pytest.approx(info["reference"] - info["motor_speed"], rel=1e-5, abs=1e-4)


def test_observed_state_is_the_plant_state_in_its_own_order():
    """spec.observed_state of decoded observations is the env's state vector (to float32 rounding): one
    observation gives a (1, 5) row, a batch (n, 5); the controllers (LQI, MPC, trim) read the state this way."""
    from hydro_gym.dynamics import State

    env = HydroSpeedEnv()
    obs, _ = env.reset(seed=4)
    rng = np.random.default_rng(4)
    rows = []
    for _ in range(60):
        obs, *_ = env.step(rng.uniform(-1, 1, 1).astype(np.float32))
        x = observed_state(decode(obs))
        assert x.shape == (1, State.SIZE) and x.dtype == np.float64
        np.testing.assert_allclose(x[0], env._task.x[0], rtol=1e-6, atol=1e-6)
        rows.append(obs)
    batch = observed_state(decode(np.stack(rows)))
    assert batch.shape == (60, State.SIZE) and np.array_equal(batch[-1], x[0])


OBS_NAMES_IDX = {
    "motor_speed": Obs.MOTOR_SPEED,
    "swash_angle": Obs.SWASH_ANGLE,
    "swash_speed": Obs.SWASH_SPEED,
    "pressure": Obs.PRESSURE,
    "current": Obs.CURRENT,
    "reference": Obs.REFERENCE,
}


def test_error_integral_is_rectangle_sum_and_resets():
    env = HydroSpeedEnv(domain_randomization=False, dt=0.01)
    env.reset(seed=0, options={"reference": 50.0})
    total = 0.0
    for _ in range(20):
        _, _, _, _, info = env.step(np.array([0.3], np.float32))
        total += (info["reference"] - info["motor_speed"]) * 0.01
    obs, _ = env.reset(seed=0)
    assert obs[Obs.ERROR_INTEGRAL] == 0.0
    env.reset(seed=0, options={"reference": 50.0})
    for _ in range(20):
        obs, *_ = env.step(np.array([0.3], np.float32))
    assert decode(obs)["error_integral"] == pytest.approx(total, rel=1e-6)


def test_reward_formula_bound_and_overshoot_asymmetry():
    cfg = TaskConfig()
    e = np.array([12.0, -12.0, 0.0, 1e6, -1e6])
    d = np.ones(5)  # travelling upward: e < 0 is overshoot
    a = np.array([0.0, 0.0, 1.0, 1.0, -1.0])
    prev = np.array([0.0, 0.0, 0.0, -1.0, 1.0])
    r = reward(e, d, a, prev, cfg)
    assert r[0] == pytest.approx(-12.0 / SPEED_SCALE, rel=1e-12)
    assert r[1] == pytest.approx(-2.0 * 12.0 / SPEED_SCALE, rel=1e-12)  # overshoot costs w_err + w_over
    assert r[2] == pytest.approx(-(0.01 + 0.01), rel=1e-12)
    assert r[3] == pytest.approx(-(2.0 + 0.01 + 0.04), rel=1e-12)
    assert r[4] == pytest.approx(-cfg.reward_bound, rel=1e-12) and cfg.reward_bound == pytest.approx(4.05)
    down = reward(np.array([-12.0, 12.0]), -np.ones(2), np.zeros(2), np.zeros(2), cfg)
    np.testing.assert_allclose(down, r[:2], rtol=1e-12)  # mirror symmetry under reversal
    env = HydroSpeedEnv()
    env.reset(seed=0)
    rng = np.random.default_rng(0)
    rs = [env.step(rng.uniform(-3, 3, 1).astype(np.float32))[1] for _ in range(400)]
    assert min(rs) >= -cfg.reward_bound and max(rs) <= 0.0


def test_reward_uses_direction_of_the_reference_step():
    env = HydroSpeedEnv(domain_randomization=False, reference_change_prob=0.0, load_prob=0.0)
    # start settled at 60 rad/s, reference 30: travelling down, so speed below 30 is overshoot
    rows = coefficient_rows(env.config.base_params, np.array([183.3]), np.array([1.45e9]))
    x0, e0 = operating_point(rows, np.array([60.0]), np.zeros(1))
    env.reset(seed=0, options={"reference": 30.0, "initial_state": x0[0]})
    assert env._task.direction[0] == -1.0
    r = reward(np.array([-5.0, 5.0]), env._task.direction, np.zeros(2), np.zeros(2), env.config)
    assert r[1] < r[0]  # 5 rad/s below the reference (beyond, travelling down) costs more


# ---------------------------------------------------------------- rendering
def test_render_rgb_array():
    env = HydroSpeedEnv(render_mode="rgb_array")
    env.reset(seed=0)
    for _ in range(50):
        env.step(np.array([0.5], np.float32))
    img = env.render()
    assert img.shape == (480, 640, 3) and img.dtype == np.uint8
    assert img.std() > 10.0  # not a blank canvas
    assert len(env._history.data["time"]) == 51
    env.reset(seed=1)
    assert len(env._history.data["time"]) == 1


def test_render_human_headless(monkeypatch):
    import matplotlib

    matplotlib.use("Agg", force=True)
    env = HydroSpeedEnv(render_mode="human", dt=0.05, episode_seconds=0.5)
    env.reset(seed=0)
    for _ in range(10):
        assert env.step(np.zeros(1, np.float32))[0].shape == (OBS_SIZE,)
    assert env.render() is None
    env.close()


def test_render_without_mode_warns():
    env = HydroSpeedEnv()
    env.reset(seed=0)
    with pytest.warns(UserWarning, match="render_mode"):
        assert env.render() is None


# ---------------------------------------------------------------- learning smoke test
def test_ppo_smoke_training_learns():
    """10^4 PPO steps (a few seconds) already beat the zero-voltage policy by far on held-out seeds.

    When written, zero voltage scored -250 per episode on seeds 1000-1007 and this run -63.
    Asserted: PPO's penalty is under 60% of the zero policy's, a margin wide enough for the
    run-to-run noise of a fixed-seed CPU run.
    """
    import torch
    from stable_baselines3 import PPO
    from stable_baselines3.common.env_util import make_vec_env

    torch.set_num_threads(1)

    def evaluate(policy) -> float:
        env = gym.make("HydroSpeed-v0")
        total = 0.0
        for k in range(8):
            obs, _ = env.reset(seed=1000 + k)
            done = False
            while not done:
                obs, r, terminated, truncated, _ = env.step(policy(obs))
                total += r
                done = terminated or truncated
        return total / 8

    zero = evaluate(lambda o: np.zeros(1, np.float32))
    model = PPO(
        "MlpPolicy",
        make_vec_env("HydroSpeed-v0", n_envs=4, seed=0),
        n_steps=256,
        batch_size=256,
        seed=0,
        device="cpu",
        verbose=0,
    )
    model.learn(10_000)
    trained = evaluate(lambda o: model.predict(o, deterministic=True)[0])
    assert zero < -150.0  # the task is not trivial
    assert trained > 0.6 * zero


@pytest.mark.parametrize("options", ["reference=80", ["reference", 80.0], 80.0])
def test_reset_options_of_a_wrong_type_raise_type_error_naming_the_mapping(options):
    # the single env (issue 9); the vector env's own reset_mask handling raises first, less clearly
    with pytest.raises(TypeError, match="reset options must be a mapping"):
        HydroSpeedEnv().reset(seed=0, options=options)


def test_a_scripted_episode_has_no_hidden_load_pulse():
    """``domain_randomization=False`` draws no load pulse unless ``load_prob`` asks for one."""
    for kwargs, expect_load in [({}, False), ({"load_prob": 0.5}, True)]:
        venv = HydroSpeedVectorEnv(num_envs=64, domain_randomization=False, **kwargs)
        venv.reset(seed=0)
        loads = []
        for _ in range(400):
            _, _, _, _, info = venv.step(np.zeros((64, 1), dtype=np.float32))
            loads.append(np.abs(info["load_torque"]).max())
        assert (max(loads) > 0.0) == expect_load
    assert HydroSpeedEnv(domain_randomization=False).config.load_prob == 0.0
    assert HydroSpeedEnv().config.load_prob == 0.5
