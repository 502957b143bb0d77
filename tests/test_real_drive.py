"""The real-drive conditions in the envs: each condition by hand, single equals vector, v0 and v1 unchanged."""

from __future__ import annotations

import dataclasses
import hashlib

import gymnasium as gym
import numpy as np
import pytest

import hydro_gym  # noqa: F401  (registers the ids)
from hydro_gym.conditions import Conditions, normal
from hydro_gym.envs import HydroSpeedEnv, HydroSpeedVectorEnv
from hydro_gym.envs.config import REAL_DRIVE, SENSORS, version_kwargs
from hydro_gym.envs.spec import SPEED_SCALE, Obs

#: Fingerprints of seeded v0 and v1 rollouts (single env, 3 episodes; vector env, 6 rows x 900 steps), taken on
#: the code before the conditions existed: with every condition off the envs must compute exactly what they did.
GOLDEN = {"HydroSpeed-v0": "438b46f04e603448b78259b8e3fad2d5", "HydroSpeed-v1": "d4fa8425bbc547fe2f3b3fda386bb81c"}


def _fingerprint(env_id: str) -> str:
    h = hashlib.sha256()
    env = gym.make(env_id)
    rng = np.random.default_rng(7)
    for ep in range(3):
        o, info = env.reset(seed=11 + ep)
        h.update(o.tobytes())
        h.update(np.array([info[k] for k in sorted(info)]).tobytes())
        done = False
        while not done:
            o, r, te, tr, info = env.step(rng.uniform(-1.2, 1.2, 1).astype(np.float32))
            h.update(o.tobytes())
            h.update(np.float64(r).tobytes())
            h.update(np.array([info[k] for k in sorted(info)]).tobytes())
            done = te or tr
    v = HydroSpeedVectorEnv(num_envs=6, **version_kwargs(env_id))
    v.reset(seed=5)
    for _ in range(900):
        o, r, te, tr, info = v.step(rng.uniform(-1.2, 1.2, (6, 1)).astype(np.float32))
        h.update(o.tobytes())
        h.update(r.tobytes())
        h.update(np.stack([info[k] for k in sorted(info) if not k.startswith("_")]).tobytes())
    return h.hexdigest()[:32]


@pytest.mark.filterwarnings("ignore:.*out of date")
@pytest.mark.parametrize("env_id", sorted(GOLDEN))
def test_v0_and_v1_are_unchanged_bit_for_bit_with_the_conditions_off(env_id):
    assert _fingerprint(env_id) == GOLDEN[env_id]


@pytest.mark.parametrize(
    "cond",
    [
        dataclasses.replace(REAL_DRIVE, measurement_delay=2),
        dataclasses.replace(REAL_DRIVE, measurement_delay=3, actuator_delay=2, randomize=True),
    ],
)
def test_a_vector_row_equals_a_single_env_bit_for_bit_with_the_conditions_on(cond):
    n = 5
    v = HydroSpeedVectorEnv(num_envs=n, conditions=cond)
    singles = [HydroSpeedEnv(conditions=cond) for _ in range(n)]
    ov, iv = v.reset(seed=3)
    o0, _ = singles[0].reset(seed=3)
    assert np.array_equal(ov[0], o0)
    rng = np.random.default_rng(0)
    for _ in range(400):
        a = rng.uniform(-1, 1, (n, 1)).astype(np.float32)
        ov, r, _, tr, iv = v.step(a)
        o0, r0, _, tr0, i0 = singles[0].step(a[0])
        assert np.array_equal(ov[0], o0) and r[0] == r0
        assert all(iv[k][0] == i0[k] for k in i0)
    assert tr0 and tr[0]
    # and through the per-row seeding of the benchmark's rollouts: row i is a single env seeded seed[i]
    from hydro_gym.controllers import rollout

    class Hold:
        def predict(self, obs, state=None, episode_start=None, deterministic=True):
            return np.full((1,) if obs.ndim == 1 else (obs.shape[0], 1), 0.4, dtype=np.float32), None

    seeds = [21, 22, 23]
    rows = rollout(HydroSpeedVectorEnv(num_envs=3, conditions=cond), Hold(), seed=seeds)
    for i, s in enumerate(seeds):
        one = rollout(HydroSpeedEnv(conditions=cond), Hold(), seed=s)
        assert np.array_equal(rows[i]["motor_speed"], one["motor_speed"])


def _true_and_seen(cond: Conditions, steps: int = 60):
    env = HydroSpeedEnv(conditions=cond, domain_randomization=False)
    obs, info = env.reset(seed=1, options={"reference": 50.0, "load_torque": 0.0, "initial_state": [0.0] * 5})
    seen, true, keys = [obs], [info], env._task._cs.keys.copy()
    for k in range(steps):
        obs, _, _, _, info = env.step(np.array([0.6 if k < 30 else -0.2], dtype=np.float32))
        seen.append(obs)
        true.append(info)
    return np.array(seen), true, keys


def test_the_speed_noise_is_the_known_sequence_and_info_keeps_the_true_signals():
    level = 1.2
    seen, true, keys = _true_and_seen(Conditions(speed_noise=level))
    w = np.array([i["motor_speed"] for i in true])
    expected = w + level * np.array([normal(keys, k, 0)[0] for k in range(len(w))])
    assert np.array_equal(seen[:, Obs.MOTOR_SPEED], np.float32(np.clip(expected / SPEED_SCALE, -10, 10)))
    ref = np.array([i["reference"] for i in true])
    assert np.allclose(seen[:, Obs.ERROR], (ref - expected) / SPEED_SCALE, atol=1e-7)
    assert np.abs(seen[:, Obs.MOTOR_SPEED] * SPEED_SCALE - w).max() > 0.5  # the observation is not the truth
    # the other measured signals are exact: no noise asked on them
    assert np.allclose(seen[:, Obs.CURRENT] * 3.0, [i["current"] for i in true], atol=1e-6)


def test_quantisation_puts_the_measured_speed_on_the_encoder_grid():
    cond = Conditions.encoder(1024, 0.005)
    seen, true, _ = _true_and_seen(cond)
    speed = seen[:, Obs.MOTOR_SPEED].astype(np.float64) * SPEED_SCALE
    q = cond.speed_quantum
    assert np.allclose(speed / q, np.round(speed / q), atol=1e-4)
    w = np.array([i["motor_speed"] for i in true])
    assert np.abs(speed - w).max() <= q / 2 + 1e-4


def test_a_one_step_actuator_delay_shifts_the_applied_voltage_by_exactly_one_step():
    env = HydroSpeedEnv(conditions=Conditions(actuator_delay=1), domain_randomization=False)
    _, info = env.reset(seed=0, options={"reference": 50.0, "load_torque": 0.0, "initial_state": [0.0] * 5})
    actions = np.random.default_rng(3).uniform(-0.5, 0.5, 20)
    applied = []
    for a in actions:
        _, _, _, _, info = env.step(np.array([a], dtype=np.float32))
        applied.append(info["voltage"])
    given = np.float32(actions).astype(np.float64) * 24.0
    assert applied[0] == 0.0  # the starting action (at rest: 0 V) holds over the first step
    assert np.array_equal(applied[1:], given[:-1])
    # and the observation's previous action is the one given, not the one applied
    obs, *_ = env.step(np.array([0.3], dtype=np.float32))
    assert obs[Obs.PREV_ACTION] == np.float32(0.3)


def test_a_measurement_delay_shows_the_speed_of_d_steps_ago():
    d = 2
    seen, true, _ = _true_and_seen(Conditions(measurement_delay=d))
    w = np.array([i["motor_speed"] for i in true])
    lagged = np.concatenate([np.full(d, w[0]), w[:-d]])
    assert np.array_equal(seen[:, Obs.MOTOR_SPEED], np.float32(lagged / SPEED_SCALE))


def test_the_pump_sags_under_load_and_wanders_within_its_bound():
    cond = Conditions(pump_sag=0.02, pump_walk=40.0, pump_walk_bound=4.0)
    env = HydroSpeedVectorEnv(num_envs=32, conditions=cond, episode_seconds=4.0)
    _, info = env.reset(seed=2, options={"load_torque": 5.0, "reference": 40.0})
    pump0 = info["pump_speed"].copy()
    lows, highs = [], []
    for _ in range(790):
        _, _, _, _, info = env.step(np.full((32, 1), 0.5, dtype=np.float32))
        dev = info["pump_speed"] - pump0 * (1 - 0.02 * 5.0)
        lows.append(dev.min())
        highs.append(dev.max())
    assert min(lows) >= -4.0 - 1e-9 and max(highs) <= 4.0 + 1e-9
    assert max(highs) > 3.0 and min(lows) < -3.0  # it does wander, up to its bound


def test_the_real_drive_task_is_registered_with_its_conditions_and_v1s_reward():
    env = gym.make("HydroSpeedReal-v0")
    cfg = env.unwrapped.config
    assert cfg.conditions == REAL_DRIVE and cfg.w_precision == 1.0 and cfg.w_action_rate == 0.05
    assert SENSORS.speed_noise == pytest.approx(1.2) and REAL_DRIVE.actuator_delay == 1
    venv = gym.make_vec("HydroSpeedReal-v0", num_envs=4)
    o, _ = venv.reset(seed=0)
    assert o.shape == (4, 9)
    with pytest.raises(ValueError, match="conditions: speed_noise must be finite and >= 0"):
        HydroSpeedEnv(conditions={"speed_noise": -1.0})
