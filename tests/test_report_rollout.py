"""hydro_gym.controllers.rollout on a vector env: per-env seeds and options, the protocol, the hooks."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest

import hydro_gym  # noqa: F401  (registers the env ids)
from baselines.pid import CascadePID
from baselines.tune import load_tuned_gains
from hydro_gym.benchmark.suites import build_suites
from hydro_gym.controllers import SERIES_INPUT_KEYS, SERIES_STATE_KEYS, reset_controller, rollout
from hydro_gym.envs import HydroSpeedVectorEnv, TaskConfig

KEYS = ("time", *SERIES_STATE_KEYS, *SERIES_INPUT_KEYS, "action", "reward", "terminated")


class Recorder:
    """A proportional speed controller that records what the loop does to it."""

    def __init__(self, with_mask: bool = True) -> None:
        self.calls: list[tuple[tuple[int, ...], np.ndarray]] = []
        self.resets: list[object] = []
        self.plants: list[tuple[np.ndarray, np.ndarray]] = []
        if not with_mask:
            self.reset = self._reset_no_mask  # type: ignore[method-assign]

    def predict(self, obs, state=None, episode_start=None, deterministic=True):
        o = np.asarray(obs)
        self.calls.append((o.shape, np.asarray(episode_start).copy()))
        a = np.clip(0.5 * o[..., :1], -1.0, 1.0).astype(np.float32)  # column 0: the speed error
        return a, state

    def reset(self, mask=None) -> None:
        self.resets.append(mask)

    def _reset_no_mask(self) -> None:
        self.resets.append("no-mask")

    def set_plants(self, pump_speed, bulk_modulus) -> None:
        self.plants.append((np.asarray(pump_speed).copy(), np.asarray(bulk_modulus).copy()))


def test_vector_rollout_equals_single_env_rollouts_exactly() -> None:
    """Per-env options (plant, reference, callable load) and seeds: row i is the single env's episode i."""
    sc = build_suites({"heldout": 3, "load": 2})
    episodes = sc["heldout"].episodes + sc["load"].episodes
    seeds = [11, 12, 13, 14, 15]
    gains = load_tuned_gains()
    venv = HydroSpeedVectorEnv(num_envs=5, episode_seconds=4.0, domain_randomization=False)
    batched = rollout(venv, CascadePID.for_env(TaskConfig(), gains), seed=seeds, options=episodes)
    assert len(batched) == 5
    for k, (opts, seed) in enumerate(zip(episodes, seeds, strict=True)):
        env = gym.make("HydroSpeed-v0", episode_seconds=4.0, domain_randomization=False, max_episode_steps=800)
        single = rollout(env, CascadePID.for_env(TaskConfig(), gains), seed=seed, options=opts)
        for key in KEYS:
            np.testing.assert_array_equal(batched[k][key], single[key], err_msg=f"episode {k} {key}")  # bit for bit
        assert batched[k]["time"].shape == (801,)


def test_per_env_seeds_reproduce_randomised_single_env_episodes() -> None:
    """No options: each row draws what a single env reset with the same seed draws."""
    venv = HydroSpeedVectorEnv(num_envs=3)
    out = rollout(venv, Recorder(), seed=[5, 6, 7], max_steps=50)
    for k, seed in enumerate((5, 6, 7)):
        single = rollout(gym.make("HydroSpeed-v0"), Recorder(), seed=seed, max_steps=50)
        for key in ("motor_speed", "reference", "load_torque", "reward"):
            np.testing.assert_array_equal(out[k][key], single[key], err_msg=key)
    assert not np.array_equal(out[0]["reference"], out[1]["reference"])  # different draws per row


def test_the_loop_calls_reset_predict_and_set_plants_as_the_protocol_says() -> None:
    opts = [{"pump_speed": p, "bulk_modulus": b, "reference": 40.0} for p, b in ((160.0, 2e9), (240.0, 4e9))]
    ctrl = Recorder()
    out = rollout(HydroSpeedVectorEnv(num_envs=2, episode_seconds=0.05), ctrl, seed=[1, 2], options=opts)
    assert ctrl.resets == [None]  # reset(mask=None): all rows, once, before the episode
    pumps, bulks = ctrl.plants[0]
    np.testing.assert_array_equal(pumps, [160.0, 240.0])  # the true plants, after the reset
    np.testing.assert_array_equal(bulks, [2e9, 4e9])
    assert [c[0] for c in ctrl.calls] == [(2, 9)] * 10  # one batched call per step, 10 steps of 5 ms
    assert ctrl.calls[0][1].tolist() == [True, True] and not any(c[1].any() for c in ctrl.calls[1:])
    for s in out:
        # the action recorded is the one applied: voltage = 24 V x action over the same interval
        np.testing.assert_allclose(s["voltage"], 24.0 * s["action"], rtol=0, atol=1e-5)
        assert s["controller_ms"].shape == s["time"].shape and np.all(s["controller_ms"] >= 0.0)


def test_a_drifting_pump_is_told_to_a_plant_aware_controller_each_time_it_moves() -> None:
    """The oracle's hook: a constant pump is told once (after the reset); a drifting one after every step it moved,
    with the pump of that step, so an oracle knows the plant of now (the ``drift`` suite's ceiling)."""
    opts = [{"pump_speed": 200.0, "bulk_modulus": 2e9, "reference": 40.0, "load_torque": 2.0}] * 2
    still = Recorder()
    rollout(HydroSpeedVectorEnv(num_envs=2, episode_seconds=0.05), still, seed=[1, 2], options=opts)
    assert len(still.plants) == 1
    drift = {"pump_sag": 0.02, "pump_walk": 5.0, "pump_walk_bound": 10.0}

    class Pumps(gym.vector.VectorWrapper):  # the pump speed the env reports after the reset and each step
        seen: list[np.ndarray] = []

        def reset(self, **kw):
            obs, info = self.env.reset(**kw)
            self.seen.append(np.asarray(info["pump_speed"]).copy())
            return obs, info

        def step(self, actions):
            out = self.env.step(actions)
            self.seen.append(np.asarray(out[-1]["pump_speed"]).copy())
            return out

    ctrl = Recorder()
    env = Pumps(HydroSpeedVectorEnv(num_envs=2, episode_seconds=0.05, conditions=drift))
    rollout(env, ctrl, seed=[1, 2], options=opts)
    # the reset, then each of the 10 steps (the walk moves every step) but the last, after which nothing runs
    assert len(ctrl.plants) == 10
    for k, (pumps, _) in enumerate(ctrl.plants):
        np.testing.assert_array_equal(pumps, env.seen[-11 + k])
    assert not np.array_equal(ctrl.plants[1][0], ctrl.plants[2][0])


def test_a_reset_without_mask_is_accepted_and_a_missing_reset_too() -> None:
    ctrl = Recorder(with_mask=False)
    rollout(HydroSpeedVectorEnv(num_envs=2, episode_seconds=0.02), ctrl, seed=0)
    assert ctrl.resets == ["no-mask"]

    class Bare:
        def predict(self, obs, state=None, episode_start=None, deterministic=True):
            return np.zeros((np.asarray(obs).shape[0], 1), np.float32), state

    out = rollout(HydroSpeedVectorEnv(num_envs=2, episode_seconds=0.02), Bare(), seed=0)
    assert all(len(s["time"]) == 5 for s in out)
    reset_controller(Bare())  # no-op, no error


def test_single_env_is_a_batch_of_one_and_max_steps_stops_it() -> None:
    ctrl = Recorder()
    s = rollout(gym.make("HydroSpeed-v0"), ctrl, seed=3, options={"reference": 30.0}, max_steps=7)
    assert isinstance(s, dict) and s["time"].shape == (8,)
    assert ctrl.calls[0][0] == (9,)  # a single env's observation stays unbatched
    assert len(ctrl.plants) == 1 and ctrl.plants[0][0].shape == (1,)


def test_wrong_number_of_options_is_refused() -> None:
    with pytest.raises(ValueError, match="one options dict per sub-env"):
        rollout(HydroSpeedVectorEnv(num_envs=2), Recorder(), options=[{}, {}, {}])


@pytest.mark.parametrize("mode", ["vector_entry_point", "sync"])
def test_make_vec_envs_give_the_same_episodes(mode: str) -> None:
    """gymnasium.make_vec in the entry-point and sync modes: per-env options and seeds land on their rows."""
    opts = [{"reference": 30.0}, {"reference": -50.0, "pump_speed": 170.0}, {"reference": -50.0}]
    ref = rollout(HydroSpeedVectorEnv(num_envs=3), Recorder(), seed=[3, 4, 5], options=opts, max_steps=40)
    env = gym.make_vec("HydroSpeed-v0", num_envs=3, vectorization_mode=mode)
    out = rollout(env, Recorder(), seed=[3, 4, 5], options=opts, max_steps=40)
    env.close()
    for a, b in zip(ref, out, strict=True):
        for key in KEYS:
            np.testing.assert_array_equal(a[key], b[key], err_msg=key)


def test_one_seed_with_per_row_options_draws_different_rows() -> None:
    """One seed for the env: later rows continue its random stream (not three copies of one draw)."""
    ctrl = Recorder()
    opts = [{"reference": 40.0}, {"reference": 40.0}, {}]
    rollout(HydroSpeedVectorEnv(num_envs=3), ctrl, seed=9, options=opts, max_steps=3)
    pumps = ctrl.plants[0][0]
    assert len(set(pumps.tolist())) == 3
    again = Recorder()
    rollout(HydroSpeedVectorEnv(num_envs=3), again, seed=9, options=opts, max_steps=3)
    np.testing.assert_array_equal(again.plants[0][0], pumps)  # and reproducible


def test_inputs_are_those_held_over_each_interval() -> None:
    """voltage[k] and load_torque[k] both act over [time[k], time[k+1]]: a load from 0.1 s shows at 0.1 s."""
    env = HydroSpeedVectorEnv(num_envs=1, episode_seconds=0.2)
    s = rollout(env, Recorder(), seed=0, options={"load_torque": lambda t: 2.0 if t >= 0.1 - 1e-9 else 0.0})[0]
    k = int(np.argmax(s["load_torque"] > 0.0))
    assert s["time"][k] == pytest.approx(0.1, abs=1e-9) and s["load_torque"][k - 1] == 0.0
    np.testing.assert_allclose(s["voltage"][:-1], 24.0 * s["action"][:-1], rtol=0, atol=1e-5)
