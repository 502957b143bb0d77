"""HydroSpeed-v1: the reward terms, the registration (v0 untouched), single env against vector env, SB3 VecEnv."""

from __future__ import annotations

import math

import gymnasium as gym
import numpy as np
import pytest

import hydro_gym  # noqa: F401  (registers the ids)
from hydro_gym.envs import HydroSpeedEnv, HydroSpeedVectorEnv, TaskConfig
from hydro_gym.envs.config import VERSIONS, version_kwargs
from hydro_gym.envs.reward import SCALAR_OPS, peak_growth, reward
from hydro_gym.envs.spec import SPEED_SCALE

V1 = VERSIONS["HydroSpeed-v1"]


def test_v0_is_registered_exactly_as_before_and_v1_with_its_weights():
    assert gym.spec("HydroSpeed-v0").kwargs == {}
    assert gym.spec("HydroSpeed-v0").max_episode_steps is None
    assert gym.spec("HydroSpeed-v1").kwargs == V1
    assert V1 == {"w_overshoot": 10.0, "w_precision": 1.0, "precision_scale": 0.1, "w_action_rate": 0.05}
    v0 = TaskConfig()
    assert (v0.w_precision, v0.w_action_rate, v0.w_overshoot) == (0.0, 0.0, 1.0)
    env = gym.make("HydroSpeed-v1", w_precision=0.25)  # a caller's keyword overrides the id's default
    cfg = env.unwrapped.config
    assert (cfg.w_precision, cfg.w_action_rate, cfg.w_overshoot) == (0.25, 0.05, 10.0)
    assert version_kwargs("hydro_gym:HydroSpeed-v1") == V1
    with pytest.raises(ValueError, match="unknown HydroSpeed id"):
        version_kwargs("HydroSpeed-v9")


def test_v1_reward_is_v0_minus_precision_and_l1_rate_by_hand():
    v0, v1 = TaskConfig(), TaskConfig(**V1)
    e = np.array([0.0, 0.5, -2.0, 30.0, -1e6])
    d = np.ones(5)
    a = np.array([0.1, 0.3, -0.2, 1.0, -1.0])
    prev = np.array([0.1, 0.0, 0.2, -1.0, 1.0])
    r0 = reward(e, d, a, prev, TaskConfig(w_overshoot=10.0))
    r1 = reward(e, d, a, prev, v1)
    hand = r0 - 1.0 * np.abs(e) / (np.abs(e) + 0.1) - 0.05 * np.abs(a - prev)
    np.testing.assert_allclose(r1, hand, rtol=1e-13, atol=1e-15)
    # at zero error and no action change only the effort term is left
    assert r1[0] == pytest.approx(-0.01 * 0.01, rel=1e-12)
    # slope at zero error: 1 / 0.1 rad/s of the precision term plus w_error / S of the plain term
    eps = 1e-6
    slope = (reward(0.0, 1.0, 0.0, 0.0, v1, SCALAR_OPS) - reward(eps, 1.0, 0.0, 0.0, v1, SCALAR_OPS)) / eps
    assert slope == pytest.approx(10.0 + 1.0 / SPEED_SCALE, rel=1e-4)
    # the bound: a huge overshoot with a full reversal of the action
    assert r1[4] == pytest.approx(-v1.reward_bound, rel=1e-6)  # |e| / (|e| + 0.1) -> 1
    assert v1.reward_bound == pytest.approx(v0.reward_bound + 2 * 9.0 + 1.0 + 2 * 0.05)
    # floats and arrays agree exactly
    for k in range(5):
        assert reward(float(e[k]), 1.0, float(a[k]), float(prev[k]), v1, SCALAR_OPS) == r1[k]


def test_v1_dither_costs_and_a_single_pulse_costs_once():
    cfg = TaskConfig(**V1)
    dither = np.tile([0.3, -0.3], 50)
    pulse = np.zeros(100)
    pulse[10] = 0.3
    cost = [
        -sum(reward(0.0, 1.0, float(u[k]), float(u[k - 1]) if k else 0.0, cfg, SCALAR_OPS) for k in range(100))
        for u in (dither, pulse)
    ]
    # L1 rate: the dither pays 0.05 * 0.6 on 99 steps; the pulse 0.05 * 0.3 twice
    assert cost[0] > 30 * cost[1]
    assert cost[1] == pytest.approx(2 * 0.05 * 0.3 + 0.01 * 0.09 + 0.01 * 2 * 0.09, rel=1e-9)


@pytest.mark.parametrize("seed", [0, 5, 9])
def test_v1_single_env_equals_vector_env_bit_for_bit(seed):
    """A batch of one seeded alike (the batched NumPy path) against the single env's float path."""
    vec = HydroSpeedVectorEnv(num_envs=1, **V1)
    single = gym.make("HydroSpeed-v1")
    obs_v, _ = vec.reset(seed=seed)
    obs_s, _ = single.reset(seed=seed)
    assert np.array_equal(obs_v[0], obs_s)
    rng = np.random.default_rng(seed)
    for _ in range(399):
        a = rng.uniform(-1, 1, (1, 1)).astype(np.float32)
        ov, rv, _, _, _ = vec.step(a)
        o, r, *_ = single.step(a[0])
        assert np.array_equal(o, ov[0]) and r == rv[0]


def test_v1_rewards_within_bound_and_v0_unchanged_by_the_new_fields():
    env1 = HydroSpeedEnv(**V1)
    env0, env0_explicit = HydroSpeedEnv(), HydroSpeedEnv(w_precision=0.0, w_action_rate=0.0, precision_scale=7.0)
    for e in (env1, env0, env0_explicit):
        e.reset(seed=3)
    rng = np.random.default_rng(1)
    for _ in range(400):
        a = rng.uniform(-2, 2, 1).astype(np.float32)
        r1 = env1.step(a)[1]
        assert -env1.config.reward_bound <= r1 <= 0.0
        assert env0.step(a)[1] == env0_explicit.step(a)[1]


@pytest.mark.parametrize("field", ["w_precision", "w_action_rate", "precision_scale"])
def test_v1_fields_are_validated(field):
    with pytest.raises(ValueError, match=field):
        HydroSpeedEnv(**{field: -1.0})
    with pytest.raises(ValueError, match=field):
        HydroSpeedEnv(**{field: math.nan})


# ---- the peak-overshoot term (an env keyword, 0 in v0 and v1) ----


_PEAK_PLANT = {"pump_speed": 160.0, "bulk_modulus": 1.2e9, "reference": 40.0, "initial_state": [0.0] * 5}


def _peak_run(w_peak: float, actions=None, reference: float = 40.0):
    """Rewards and speeds of a step 0 -> 40 rad/s; ``actions=None``: the adaptive LQI with a fast 40 ms prefilter
    acts (it overshoots this compliant plant by about 16 %), and its actions are returned to replay."""
    from baselines.lqi import AdaptiveLQI

    env = HydroSpeedEnv(w_peak_overshoot=w_peak, reference_change_prob=0.0, load_prob=0.0)
    obs, _ = env.reset(seed=4, options={**_PEAK_PLANT, "load_torque": 0.0, "reference": reference})
    ctrl = AdaptiveLQI(TaskConfig(), reference_tf=0.04) if actions is None else None
    rewards, speeds, taken = [], [], []
    for k in range(200):
        if ctrl is not None:
            a = np.asarray(ctrl.predict(obs[None], deterministic=True)[0], dtype=np.float32).reshape(1)
        else:
            a = np.array([actions[k]], dtype=np.float32)
        obs, r, _, _, info = env.step(a)
        rewards.append(r)
        speeds.append(info["motor_speed"])
        taken.append(float(a[0]))
    return np.array(rewards), np.array(speeds), taken


def test_peak_overshoot_term_sums_to_the_overshoot_metric():
    """Summed over a step response from rest the term is w * overshoot_pct / 100, paid once at the peak's growth."""
    from hydro_gym.metrics import overshoot_pct

    r0, y, actions = _peak_run(0.0)
    r1, y1, _ = _peak_run(50.0, actions)
    assert np.array_equal(y, y1)
    want = overshoot_pct(y, 0.0, 40.0)
    assert 5.0 < want < 100.0  # the test needs an overshoot below the cap
    assert np.sum(r0 - r1) == pytest.approx(50.0 * want / 100.0, rel=1e-9)
    # paid only while the peak grows: not on the steps where the speed falls back
    grows = np.diff(np.maximum.accumulate(np.maximum(y - 40.0, 0.0)), prepend=0.0) > 0
    assert np.all((r0 - r1)[~grows] == 0.0) and np.all((r0 - r1)[grows] > 0.0)
    # no overshoot, no term: the same speeds scored against a set value they never reach
    r0, y0, _ = _peak_run(0.0, actions, reference=100.0)
    r1, _, _ = _peak_run(50.0, actions, reference=100.0)
    assert np.array_equal(y0, y) and np.array_equal(r0, r1)


def test_peak_overshoot_term_restarts_at_a_set_value_change():
    """A second step has its own peak, as a fraction of its own step (the distance when the set value changed)."""
    _, y, actions = _peak_run(0.0, reference=lambda t: 40.0 if t < 0.5 else 25.0)
    r0, _, _ = _peak_run(0.0, actions, reference=lambda t: 40.0 if t < 0.5 else 25.0)
    r1, y1, _ = _peak_run(20.0, actions, reference=lambda t: 40.0 if t < 0.5 else 25.0)
    assert np.array_equal(y, y1)
    k = 99  # the step ending at 0.5 s: the last one scored against 40 rad/s, whose end speed starts step two
    first = max(0.0, float(np.max(y[: k + 1] - 40.0))) / 40.0
    second = max(0.0, float(np.max(25.0 - y[k + 1 :]))) / abs(25.0 - y[k])
    assert first > 0.05 and second > 0.0
    assert np.sum(r0 - r1) == pytest.approx(20.0 * (first + second), rel=1e-9)
    assert np.sum((r0 - r1)[: k + 1]) == pytest.approx(20.0 * first, rel=1e-9)


@pytest.mark.parametrize("seed", [0, 5, 7])
def test_peak_overshoot_single_env_equals_vector_env_bit_for_bit(seed):
    """The float path and the batched path of the term, across a set-value change (every episode has one)."""
    kw = {**V1, "w_peak_overshoot": 30.0, "reference_change_prob": 1.0}
    vec = HydroSpeedVectorEnv(num_envs=1, **kw)
    single = HydroSpeedEnv(**kw)
    obs_v, _ = vec.reset(seed=seed)
    assert np.array_equal(obs_v[0], single.reset(seed=seed)[0])
    plain = HydroSpeedEnv(**{**kw, "w_peak_overshoot": 0.0})
    plain.reset(seed=seed)
    rng = np.random.default_rng(seed)
    paid = 0.0
    for _ in range(399):
        a = rng.uniform(-1, 1, (1, 1)).astype(np.float32)
        ov, rv, _, _, _ = vec.step(a)
        o, r, *_ = single.step(a[0])
        assert np.array_equal(o, ov[0]) and r == rv[0]
        assert -single.config.reward_bound <= r <= 0.0
        paid += plain.step(a[0])[1] - r
    assert paid > 0.0  # random actions overshoot: the term was evaluated
    assert TaskConfig(**kw).reward_bound == pytest.approx(TaskConfig(**V1).reward_bound + 2 * 30.0)


def test_peak_overshoot_weight_is_validated():
    for bad in (-1.0, math.nan):
        with pytest.raises(ValueError, match="w_peak_overshoot"):
            HydroSpeedEnv(w_peak_overshoot=bad)


def test_peak_overshoot_step_has_a_floor_and_old_pickles_get_the_memory():
    """A set value within PEAK_STEP_FLOOR of the speed divides by the floor; a TaskBatch pickled before the term
    existed loads with an empty memory (and the term off, as it was)."""
    import pickle

    from hydro_gym.envs.core import TaskBatch
    from hydro_gym.envs.reward import PEAK_CAP, PEAK_STEP_FLOOR

    env = HydroSpeedEnv(w_peak_overshoot=1.0, reference_change_prob=0.0, load_prob=0.0)
    env.reset(seed=0, options={"reference": 4.0, "initial_state": [0.0] * 5})
    assert env.unwrapped._task.step_size[0] == PEAK_STEP_FLOOR
    env.reset(seed=0, options={"reference": 40.0, "initial_state": [0.0] * 5})
    assert env.unwrapped._task.step_size[0] == 40.0
    g, new = peak_growth(-1e9, 1.0, 0.0, 40.0, SCALAR_OPS)
    assert g == new == PEAK_CAP  # capped: one step pays at most PEAK_CAP w
    task = TaskBatch(TaskConfig(), 2)
    state = task.__getstate__()
    del state["peak"], state["step_size"]
    old = TaskBatch.__new__(TaskBatch)
    old.__setstate__(state)
    assert np.array_equal(old.peak, np.zeros(2)) and np.array_equal(old.step_size, np.full(2, PEAK_STEP_FLOOR))
    assert isinstance(pickle.loads(pickle.dumps(old)), TaskBatch)
