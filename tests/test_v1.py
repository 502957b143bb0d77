"""HydroSpeed-v1: the reward terms, the registration (v0 untouched), single env against vector env, SB3 VecEnv."""

from __future__ import annotations

import math

import gymnasium as gym
import numpy as np
import pytest

import hydro_gym  # noqa: F401  (registers the ids)
from hydro_gym.envs import HydroSpeedEnv, HydroSpeedVectorEnv, TaskConfig
from hydro_gym.envs.config import VERSIONS, version_kwargs
from hydro_gym.envs.reward import SCALAR_OPS, reward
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
