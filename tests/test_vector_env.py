"""HydroSpeedVectorEnv: make_vec modes, equality with the single env, autoreset, errors, 10^5-step stress."""

from __future__ import annotations

import dataclasses
import math
import pickle

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.vector import AutoresetMode

import hydro_gym  # noqa: F401  (registers the ids)
from hydro_gym.dynamics import Coef, State
from hydro_gym.envs import HydroSpeedEnv, HydroSpeedVectorEnv
from hydro_gym.envs.config import REAL_DRIVE
from hydro_gym.envs.core import INFO_KEYS
from hydro_gym.envs.spec import OBS_BOUND, OBS_SIZE

#: The real drive with each episode drawing its own levels (the training distribution's form).
REAL_RANDOM = {**dataclasses.asdict(REAL_DRIVE), "randomize": True}


def test_make_vec_returns_native_vector_env():
    envs = gym.make_vec("HydroSpeed-v0", num_envs=8)
    assert isinstance(envs.unwrapped, HydroSpeedVectorEnv)
    assert envs.metadata["autoreset_mode"] == AutoresetMode.NEXT_STEP
    assert envs.max_episode_steps == 400
    obs, info = envs.reset(seed=0)
    assert obs.shape == (8, OBS_SIZE) and obs.dtype == np.float32
    assert envs.observation_space.contains(obs)
    obs, r, te, tr, info = envs.step(envs.action_space.sample())
    assert r.shape == te.shape == tr.shape == (8,) and te.dtype == tr.dtype == np.bool_
    for k in INFO_KEYS:
        assert info[k].shape == (8,) and info["_" + k].all()


@pytest.mark.parametrize("mode", ["sync", "async"])
def test_make_vec_sync_async_first_env_matches_native(mode):
    """Sub-env 0 of every mode is a HydroSpeedEnv seeded with the reset seed: identical first episodes.

    (After an autoreset they differ by design: the native env's sub-envs share one generator.)
    """
    kw = {"episode_seconds": 0.1}
    native = gym.make_vec("HydroSpeed-v0", num_envs=2, vectorization_mode="vector_entry_point", **kw)
    other = gym.make_vec("HydroSpeed-v0", num_envs=2, vectorization_mode=mode, **kw)
    try:
        assert other.metadata["autoreset_mode"] == AutoresetMode.NEXT_STEP
        o1, i1 = native.reset(seed=9)
        o2, i2 = other.reset(seed=9)
        np.testing.assert_array_equal(o1[0], o2[0])  # tolerance 0
        rng = np.random.default_rng(0)
        for _ in range(20):  # the whole first episode, up to its truncation
            a = rng.uniform(-1, 1, (2, 1)).astype(np.float32)
            s1, s2 = native.step(a), other.step(a)
            np.testing.assert_array_equal(s1[0][0], s2[0][0])
            assert s1[1][0] == s2[1][0] and s1[2][0] == s2[2][0] and s1[3][0] == s2[3][0]
            assert s1[4]["motor_speed"][0] == s2[4]["motor_speed"][0]
    finally:
        native.close()
        other.close()


@pytest.mark.parametrize(
    "kwargs, options",
    [
        ({}, None),
        ({"reference_change_prob": 1.0, "load_prob": 1.0, "moving_start_prob": 0.5, "dt": 0.004}, None),
        ({"max_current": math.inf, "domain_randomization": False}, {"reference": lambda t: 50.0 * math.sin(9.0 * t)}),
        ({}, {"load_torque": lambda t: 5.0 * (t > 0.2), "reference": -60.0, "pump_speed": 240.0}),
        # moving references (tests/test_training_draws.py), alone and on the real drive
        ({"moving_reference_prob": 0.6}, None),
        ({"moving_reference_prob": 0.6, "conditions": REAL_RANDOM}, None),
    ],
)
def test_vector_env_equals_single_env_step_by_step(kwargs, options):
    """num_envs=1: the same draws, the same physics, the same autoreset as single-env reset().

    The single env steps in float arithmetic, the vector env in NumPy: equal to the last bit.
    """
    single = HydroSpeedEnv(episode_seconds=0.5, **kwargs)
    vec = HydroSpeedVectorEnv(num_envs=1, episode_seconds=0.5, **kwargs)
    o1, i1 = single.reset(seed=123, options=options)
    o2, i2 = vec.reset(seed=123, options=options)
    np.testing.assert_array_equal(o1, o2[0])
    rng = np.random.default_rng(1)
    reset_next = False
    for _ in range(500):  # several episodes
        a = rng.uniform(-1.5, 1.5, 1).astype(np.float32)
        if reset_next:
            o1, i1 = single.reset()
            r1, te1, tr1 = 0.0, False, False
        else:
            o1, r1, te1, tr1, i1 = single.step(a)
        o2, r2, te2, tr2, i2 = vec.step(a[None, :])
        np.testing.assert_array_equal(o1, o2[0])  # tolerance 0
        assert (r1, te1, tr1) == (r2[0], te2[0], tr2[0])
        assert all(i1[k] == i2[k][0] for k in INFO_KEYS)
        reset_next = te1 or tr1


def test_each_sub_env_equals_a_single_env_with_its_options():
    """Per-env plants and options (set through reset_mask) and per-env actions, one kernel call."""
    per_env = [
        {"pump_speed": 150.0, "bulk_modulus": 1e9, "reference": 60.0, "load_torque": 0.0, "initial_state": [0.0] * 5},
        {"pump_speed": 250.0, "bulk_modulus": 5e9, "reference": -75.0, "load_torque": 4.0, "initial_state": [0.0] * 5},
        {
            "pump_speed": 183.3,
            "bulk_modulus": 1.45e9,
            "reference": 20.0,
            "load_torque": lambda t: 5.0 if t > 0.5 else 0.0,
            "initial_state": [0.0, 0.0, -0.1, -1e6, -40.0],
        },
    ]
    vec = HydroSpeedVectorEnv(num_envs=3)
    vec.reset(seed=0)
    singles = [HydroSpeedEnv() for _ in per_env]
    for k, opts in enumerate(per_env):
        mask = np.zeros(3, dtype=bool)
        mask[k] = True
        obs_v, _ = vec.reset(options={"reset_mask": mask, **opts})
        obs_s, _ = singles[k].reset(seed=k, options=opts)
        np.testing.assert_array_equal(obs_v[k], obs_s)
    rng = np.random.default_rng(3)
    for _ in range(200):
        a = rng.uniform(-1, 1, (3, 1)).astype(np.float32)
        ov, rv, _, _, iv = vec.step(a)
        for k, env in enumerate(singles):
            os_, rs, _, _, is_ = env.step(a[k])
            np.testing.assert_array_equal(ov[k], os_)
            assert rv[k] == rs and iv["pressure"][k] == is_["pressure"]


def test_next_step_autoreset_semantics():
    vec = HydroSpeedVectorEnv(num_envs=4, dt=0.01, episode_seconds=0.05)
    vec.reset(seed=0)
    a = np.zeros((4, 1), np.float32)
    for k in range(1, 6):
        _, r, te, tr, info = vec.step(a)
        assert tr.all() == (k == 5) and not te.any()
    old_ps = info["pump_speed"].copy()
    obs, r, te, tr, info = vec.step(np.ones((4, 1), np.float32))  # action ignored: these envs reset
    assert (r == 0.0).all() and not te.any() and not tr.any()
    assert (info["time"] == 0.0).all() and (obs[:, 8] == np.float32(info["voltage"] / 24.0)).all()
    assert (info["pump_speed"] != old_ps).all()  # fresh per-env draws
    _, _, _, tr, info = vec.step(a)
    assert (info["time"] == pytest.approx(0.01)) and not tr.any()


def test_vector_seeded_determinism_and_pickle():
    def run(envs, steps, seed=5):
        rng = np.random.default_rng(seed)
        return [envs.step(rng.uniform(-1, 1, (16, 1)).astype(np.float32)) for _ in range(steps)]

    a, b = HydroSpeedVectorEnv(num_envs=16, episode_seconds=0.3), HydroSpeedVectorEnv(num_envs=16, episode_seconds=0.3)
    a.reset(seed=11)
    b.reset(seed=11)
    for sa, sb in zip(run(a, 70), run(b, 70), strict=True):
        np.testing.assert_array_equal(sa[0], sb[0])
        np.testing.assert_array_equal(sa[1], sb[1])
    clone = pickle.loads(pickle.dumps(a))
    for sa, sc in zip(run(a, 150, seed=6), run(clone, 150, seed=6), strict=True):  # includes autoresets
        np.testing.assert_array_equal(sa[0], sc[0])
        np.testing.assert_array_equal(sa[1], sc[1])
        np.testing.assert_array_equal(sa[3], sc[3])


def test_sub_envs_draw_different_episodes():
    vec = HydroSpeedVectorEnv(num_envs=64)
    _, info = vec.reset(seed=0)
    assert len(np.unique(info["pump_speed"])) == 64 and len(np.unique(info["reference"])) == 64
    assert info["pump_speed"].min() >= 150.0 and info["pump_speed"].max() <= 250.0


def test_max_episode_steps_caps_the_clock():
    vec = HydroSpeedVectorEnv(num_envs=2, max_episode_steps=3)
    vec.reset(seed=0)
    flags = [vec.step(np.zeros((2, 1), np.float32))[3].all() for _ in range(3)]
    assert flags == [False, False, True]


@pytest.mark.parametrize(
    "bad, match",
    [
        (np.zeros((3, 1)), "shape"),
        (np.zeros(4), "shape"),
        (np.zeros((4, 2)), "shape"),
        (np.full((4, 1), np.nan), "finite"),
        (np.array([[0.0], [np.inf], [0.0], [0.0]]), "finite"),
    ],
)
def test_vector_bad_actions_raise(bad, match):
    vec = HydroSpeedVectorEnv(num_envs=4)
    vec.reset(seed=0)
    with pytest.raises(ValueError, match=match):
        vec.step(bad)


@pytest.mark.parametrize(
    "kwargs, match",
    [
        ({"num_envs": 0}, "num_envs"),
        ({"num_envs": 2.5}, "num_envs"),
        ({"max_episode_steps": 0}, "max_episode_steps"),
        ({"render_mode": "ansi"}, "render_mode"),
        ({"dt": -0.005}, "dt"),
        ({"no_such_keyword": 1}, "no_such_keyword"),
    ],
)
def test_vector_bad_keywords_raise(kwargs, match):
    with pytest.raises(ValueError, match=match):
        HydroSpeedVectorEnv(**kwargs)


def test_vector_bad_reset_arguments_raise():
    vec = HydroSpeedVectorEnv(num_envs=3)
    with pytest.raises(ValueError, match="first reset"):
        vec.reset(seed=0, options={"reset_mask": np.array([True, False, False])})
    with pytest.raises(ValueError, match="one integer seed"):
        vec.reset(seed=[1, 2, 3])
    with pytest.raises(ValueError, match="unknown reset option"):
        vec.reset(seed=0, options={"referenc": 3.0})
    with pytest.raises(ValueError, match="reset_mask"):
        vec.reset(seed=0, options={"reset_mask": np.array([1, 0, 1])})
    with pytest.raises(RuntimeError, match="reset"):
        HydroSpeedVectorEnv(num_envs=2).step(np.zeros((2, 1)))


def test_random_stress_1e5_steps_stays_physical():
    """1000 sub-envs x 100 steps over the full randomisation ranges, bang-bang and noise actions.

    Bounds: the current within the drive limit and the angle within the stop (exact, 1e-12
    slack); motor speed within twice the full-stroke speed of each plant (the lightly damped
    pressure/inertia mode overshoots under bang-bang reversals); pressure within 40 MPa.
    """
    n, steps = 1000, 100
    vec = HydroSpeedVectorEnv(num_envs=n, episode_seconds=0.25, moving_start_prob=0.5, load_prob=0.8)
    obs, _ = vec.reset(seed=2024)
    task = vec._task
    rng = np.random.default_rng(0)
    hold = rng.choice([-1.0, 1.0], (n, 1))
    resets = 0
    for _ in range(steps):
        hold = np.where(rng.random((n, 1)) < 0.1, rng.uniform(-1.5, 1.5, (n, 1)), hold)
        a = np.where(rng.random((n, 1)) < 0.5, hold, rng.uniform(-1.5, 1.5, (n, 1))).astype(np.float32)
        obs, r, te, tr, info = vec.step(a)
        resets += int(tr.sum())
        x = task.x
        assert np.isfinite(x).all() and np.isfinite(obs).all() and np.isfinite(r).all()
        assert not te.any()
        assert (np.abs(obs) <= OBS_BOUND).all()
        assert (r <= 0.0).all() and (r >= -vec.config.reward_bound).all()
        assert (np.abs(x[:, State.CURRENT]) <= 3.0 + 1e-12).all()
        assert (np.abs(x[:, State.SWASH_ANGLE]) <= math.radians(15.0) + 1e-12).all()
        # Kp tan(theta_max) / Dm
        full_stroke = task.p[:, Coef.KFLOW] * math.tan(math.radians(15.0)) / task.p[:, Coef.DM]
        assert (np.abs(x[:, State.MOTOR_SPEED]) <= 2.0 * full_stroke).all()
        assert (np.abs(x[:, State.PRESSURE]) <= 40e6).all()
    assert resets == n  # every 50-step episode ended once (then one reset step, 49 more steps)
