"""hydro_gym.sb3.HydroSpeedVecEnv: SB3 semantics, equivalence with DummyVecEnv step for step, pickling, SB3 use."""

from __future__ import annotations

import pickle
import subprocess
import sys

import gymnasium as gym
import numpy as np
import pytest
from stable_baselines3 import PPO, SAC
from stable_baselines3.common.monitor import Monitor
from stable_baselines3.common.vec_env import DummyVecEnv, VecCheckNan, VecMonitor, VecNormalize

import hydro_gym  # noqa: F401  (registers HydroSpeed-v0)
from hydro_gym.envs import HydroSpeedEnv
from hydro_gym.sb3 import HydroSpeedVecEnv

SHORT = {"episode_seconds": 0.25}  # 50 steps per episode: several auto-resets in a short test


def _dummy(n: int, **kwargs) -> DummyVecEnv:
    return DummyVecEnv([lambda: gym.make("HydroSpeed-v0", **kwargs) for _ in range(n)])


def _assert_same_step(a, b, t):
    """Observations, rewards, dones and SB3's info keys equal exactly (tolerance 0: same arithmetic)."""
    (oa, ra, da, ia), (ob, rb, db, ib) = a, b
    assert np.array_equal(oa, ob), f"obs differ at step {t}"
    assert ra.dtype == rb.dtype == np.float32 and np.array_equal(ra, rb), f"rewards differ at step {t}"
    assert np.array_equal(da, db), f"dones differ at step {t}"
    for k in range(len(ia)):
        assert ia[k]["TimeLimit.truncated"] == ib[k]["TimeLimit.truncated"], (t, k)
        assert ("terminal_observation" in ia[k]) == ("terminal_observation" in ib[k]), (t, k)
        if "terminal_observation" in ia[k]:
            assert np.array_equal(ia[k]["terminal_observation"], ib[k]["terminal_observation"]), (t, k)


def _run_both(native, dummy, steps, rng):
    dones = 0
    for t in range(steps):
        actions = rng.uniform(-1.2, 1.2, (native.num_envs, 1)).astype(np.float32)
        a = native.step(actions)
        b = dummy.step(actions)
        _assert_same_step(a, b, t)
        dones += int(a[2].sum())
    return dones


@pytest.mark.parametrize("kwargs, steps", [(SHORT, 260), ({}, 850)])
def test_equivalent_to_dummy_vec_env_step_for_step(kwargs, steps):
    """Seeds seed+k, auto-resets from each env's own stream, re-reset without and with a new seed."""
    n = 4
    native, dummy = HydroSpeedVecEnv(n, **kwargs), _dummy(n, **kwargs)
    assert native.seed(11) == dummy.seed(11) == [11, 12, 13, 14]
    assert np.array_equal(native.reset(), dummy.reset())
    rng = np.random.default_rng(0)
    dones = _run_both(native, dummy, steps, rng)
    assert dones >= 2 * n  # every env auto-reset at least twice
    # a reset without seed() continues each env's stream, as DummyVecEnv's env.reset(seed=None) does
    assert np.array_equal(native.reset(), dummy.reset())
    _run_both(native, dummy, 60, rng)
    native.seed(3)
    dummy.seed(3)
    assert np.array_equal(native.reset(), dummy.reset())
    _run_both(native, dummy, 60, rng)
    for k in range(n):
        assert native.reset_infos[k] == dummy.reset_infos[k]


def test_seed_k_is_a_single_env_seeded_seed_plus_k():
    native = HydroSpeedVecEnv(3, seed=5)
    obs = native.reset()
    for k in range(3):
        single, info = HydroSpeedEnv().reset(seed=5 + k)
        assert np.array_equal(obs[k], single)
        assert native.reset_infos[k] == info


def test_full_info_matches_dummy_infos():
    native, dummy = HydroSpeedVecEnv(3, full_info=True, **SHORT), _dummy(3, **SHORT)
    native.seed(0)
    dummy.seed(0)
    native.reset()
    dummy.reset()
    for _ in range(120):
        actions = np.full((3, 1), 0.4, np.float32)
        _, _, _, ia = native.step(actions)
        _, _, _, ib = dummy.step(actions)
        for a, b in zip(ia, ib, strict=True):
            assert {k: v for k, v in a.items() if k != "terminal_observation"} == {
                k: v for k, v in b.items() if k != "terminal_observation"
            }


def test_set_options_reach_each_env_once():
    native, dummy = HydroSpeedVecEnv(2), _dummy(2)
    opts = [{"reference": 30.0, "pump_speed": 200.0}, {"reference": -50.0}]
    for v in (native, dummy):
        v.seed(1)
        v.set_options(opts)
    assert np.array_equal(native.reset(), dummy.reset())
    assert native.reset_infos[0]["reference"] == 30.0 and native.reset_infos[1]["reference"] == -50.0
    _run_both(native, dummy, 30, np.random.default_rng(1))
    assert np.array_equal(native.reset(), dummy.reset())  # options are used once
    assert native.reset_infos[0]["reference"] != 30.0


def test_terminated_episode_is_not_truncated(monkeypatch):
    """A fault (terminated) sets done and terminal_observation, with TimeLimit.truncated False."""
    env = HydroSpeedVecEnv(3, seed=0, **SHORT)
    env.reset()
    step = env.venv.step

    def faulty(actions):
        obs, r, term, trunc, info = step(actions)
        term[1] = True
        trunc[1] = True  # terminated wins, as in DummyVecEnv
        return obs, r, term, trunc, info

    monkeypatch.setattr(env.venv, "step", faulty)
    obs, _, dones, infos = env.step(np.zeros((3, 1), np.float32))
    assert dones.tolist() == [False, True, False]
    assert infos[1]["TimeLimit.truncated"] is False and "terminal_observation" in infos[1]
    assert infos[0]["TimeLimit.truncated"] is False and "terminal_observation" not in infos[0]
    assert not np.array_equal(obs[1], infos[1]["terminal_observation"])  # obs is the new episode's first


def test_truncation_flags_and_new_first_observation():
    env = HydroSpeedVecEnv(2, seed=4, **SHORT)
    env.reset()
    single = HydroSpeedEnv(**SHORT)
    single.reset(seed=4)
    for t in range(50):
        obs, _, dones, infos = env.step(np.zeros((2, 1), np.float32))
        s_obs, _, _, s_trunc, _ = single.step(np.zeros(1, np.float32))
        assert dones.tolist() == [t == 49] * 2
    assert s_trunc
    assert all(i["TimeLimit.truncated"] is True for i in infos)
    assert np.array_equal(infos[0]["terminal_observation"], s_obs)
    assert np.array_equal(obs[0], single.reset()[0])  # env 0's next episode from its own stream


def test_pickle_round_trip_continues_identically():
    env = HydroSpeedVecEnv(3, seed=2, **SHORT)
    env.reset()
    rng = np.random.default_rng(5)
    for _ in range(70):
        env.step(rng.uniform(-1, 1, (3, 1)).astype(np.float32))
    clone = pickle.loads(pickle.dumps(env))
    for t in range(130):  # crosses two more auto-resets
        actions = rng.uniform(-1, 1, (3, 1)).astype(np.float32)
        _assert_same_step(env.step(actions), clone.step(actions), t)


def test_attributes_methods_and_wrapping():
    env = HydroSpeedVecEnv(3, seed=0, dt=0.01)
    assert env.get_attr("render_mode") == [None] * 3
    assert [c.dt for c in env.get_attr("config", indices=[0, 2])] == [0.01, 0.01]
    assert env.has_attr("config") and not env.has_attr("no_such_attribute")
    env.set_attr("marker", 7)
    assert env.get_attr("marker", 1) == [7]
    with pytest.raises(ValueError, match="all of them"):
        env.set_attr("marker", 8, indices=[0])
    calls = []
    env.set_attr("probe", lambda x: calls.append(x) or 2 * x)
    assert env.env_method("probe", 4, indices=[1, 2]) == [8, 8]
    assert calls == [4]  # called once on the shared native env
    assert env.env_is_wrapped(Monitor) == [False] * 3
    assert env.metadata["render_fps"] == 100.0
    with pytest.raises(gym.error.ResetNeeded):
        env.step(np.zeros((3, 1), np.float32))
    env.close()


def test_vec_check_nan_monitor_normalize_and_training():
    """SB3's VecEnv checks (VecCheckNan raising on NaN/inf), VecMonitor's episode stats, PPO and SAC learn."""
    env = VecCheckNan(VecMonitor(HydroSpeedVecEnv(8, seed=0, **SHORT)), raise_exception=True)
    env.reset()
    infos = []
    for _ in range(60):
        _, _, _, infos = env.step(np.random.default_rng(0).uniform(-1, 1, (8, 1)).astype(np.float32))
        if any("episode" in i for i in infos):
            break
    assert all(i["episode"]["l"] == 50 for i in infos)
    venv = VecNormalize(VecMonitor(HydroSpeedVecEnv(8, seed=0, **SHORT)))
    PPO("MlpPolicy", venv, n_steps=32, batch_size=128, n_epochs=1, seed=0, device="cpu").learn(512)
    SAC("MlpPolicy", VecMonitor(HydroSpeedVecEnv(4, seed=0, **SHORT)), learning_starts=50, seed=0, device="cpu").learn(
        100
    )


def test_render_is_env_0():
    env = HydroSpeedVecEnv(2, seed=9, render_mode="rgb_array")
    env.reset()
    single = HydroSpeedEnv(render_mode="rgb_array")
    single.reset(seed=9)
    for _ in range(20):
        env.step(np.full((2, 1), 0.5, np.float32))
        single.step(np.full(1, 0.5, np.float32))
    frame = env.render()
    assert frame is not None and frame.shape == (480, 640, 3)
    assert np.array_equal(frame, single.render())
    assert len(env.get_images()) == 1
    assert env.metadata["render_fps"] == 200.0


def test_import_hydro_gym_does_not_import_sb3():
    code = "import sys, hydro_gym, hydro_gym.envs; assert 'stable_baselines3' not in sys.modules"
    subprocess.run([sys.executable, "-c", code], check=True)


def test_v1_native_equals_dummy_over_v1_single_envs():
    n = 3
    native = HydroSpeedVecEnv(n, env_id="HydroSpeed-v1", **SHORT)
    dummy = DummyVecEnv([lambda: gym.make("HydroSpeed-v1", **SHORT) for _ in range(n)])
    assert native.venv.config.w_precision == 1.0
    native.seed(4)
    dummy.seed(4)
    assert np.array_equal(native.reset(), dummy.reset())
    assert _run_both(native, dummy, 120, np.random.default_rng(2)) >= n
