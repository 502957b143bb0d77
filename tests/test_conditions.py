"""The real-drive conditions module by hand: noise, quantisation, delays, drift, validation."""

from __future__ import annotations

import numpy as np
import pytest

from hydro_gym.conditions import NOISE_CHANNELS, Conditions, ConditionState, episode_keys, normal, uniform


def test_the_noise_of_a_key_does_not_depend_on_its_batch_and_is_standard_normal():
    keys = np.random.default_rng(0).integers(0, 2**63, size=4096, dtype=np.uint64)
    steps = np.arange(4096) % 7
    batch = normal(keys, steps, 2)
    alone = np.array([normal(keys[i : i + 1], steps[i], 2)[0] for i in range(0, 4096, 97)])
    assert np.array_equal(batch[::97], alone)  # bit for bit, whatever the batch
    many = normal(np.repeat(keys[:1], 200_000), np.arange(200_000), 0)
    assert abs(many.mean()) < 0.01 and abs(many.std() - 1.0) < 0.01 and np.abs(many).max() <= 6.0
    # steps and channels give independent streams
    assert abs(np.corrcoef(normal(keys, 3, 0), normal(keys, 4, 0))[0, 1]) < 0.05
    assert abs(np.corrcoef(normal(keys, 3, 0), normal(keys, 3, 1))[0, 1]) < 0.05


def _state(cond: Conditions, n: int = 3, start: float = 0.25) -> ConditionState:
    st = ConditionState(cond, n, 9)
    st.reset(np.arange(n), episode_keys(np.random.default_rng(1).random((n, 16))), np.full(n, start))
    return st


def test_noise_has_its_level_and_quantisation_its_quantum():
    st = _state(Conditions(speed_noise=1.2, pressure_noise=2e4, speed_quantum=0.5), n=2000)
    true = np.tile([40.0, 1.0, 0.1, 3e6, 1.0], (2000, 1))
    m = st.measure(true)
    assert np.allclose(m[:, 0] / 0.5, np.round(m[:, 0] / 0.5))  # on the quantum's grid
    assert abs((m[:, 0] - 40.0).std() - np.hypot(1.2, 0.5 / np.sqrt(12))) < 0.08
    assert abs((m[:, 3] - 3e6).std() - 2e4) < 1.5e3
    assert np.array_equal(m[:, [1, 2, 4]], true[:, [1, 2, 4]])  # channels without noise are exact
    expected = st.noise[:, 0] * normal(st.keys, st.steps, 0)
    assert np.array_equal(m[:, 3] - 3e6, st.noise[:, 3] * normal(st.keys, st.steps, NOISE_CHANNELS.index("pressure")))
    assert np.allclose(np.round((true[:, 0] + expected) / 0.5) * 0.5, m[:, 0])


@pytest.mark.parametrize("d", [0, 1, 3])
def test_a_measurement_delay_of_d_steps_shows_the_observation_of_d_steps_ago(d):
    st = _state(Conditions(measurement_delay=d))
    seen = []
    for k in range(8):
        obs = np.full((3, 9), float(k))
        seen.append(st.observe(obs)[0, 0])
    assert seen == [float(max(k - d, 0)) for k in range(8)]  # the first observation until the line fills


@pytest.mark.parametrize("d", [0, 1, 2])
def test_an_actuator_delay_of_d_steps_applies_the_action_of_d_steps_ago(d):
    st = _state(Conditions(actuator_delay=d), start=0.25)
    applied = [st.apply_action(np.full(3, 0.1 * (k + 1)))[0] for k in range(6)]
    given = [0.1 * (k + 1) for k in range(6)]
    assert applied == [given[k - d] if k >= d else 0.25 for k in range(6)]


def test_the_pump_sags_under_load_and_its_walk_stays_bounded():
    st = _state(Conditions(pump_sag=0.02, pump_walk=20.0, pump_walk_bound=3.0), n=64)
    pump0 = np.full(64, 200.0)
    path = []
    for _ in range(2000):
        path.append(st.pump(pump0, np.zeros(64), 0.005) - 200.0)
        st.steps += 1
    walk = np.array(path)
    assert np.abs(walk).max() <= 3.0 and np.abs(walk).max() > 2.0  # it reaches its bound, never beyond
    sag = st.pump(pump0, np.full(64, 5.0), 0.005) - st.walk
    assert np.allclose(sag, 200.0 * (1 - 0.1))


def test_levels_are_validated_with_one_line_errors():
    for bad, match in [
        ({"speed_noise": -1.0}, "speed_noise must be finite and >= 0"),
        ({"measurement_delay": 1.5}, "measurement_delay must be an integer"),
        ({"actuator_delay": 99}, r"actuator_delay must be an integer number of steps in \[0, 50\]"),
        ({"pump_sag": 0.5}, "pump_sag must be < 0.2"),
        ({"randomize": 1}, "randomize must be true or false"),
    ]:
        with pytest.raises(ValueError, match=match):
            Conditions(**bad)
    with pytest.raises(ValueError, match=r"unknown field\(s\) \['noise'\]"):
        Conditions.from_value({"noise": 1.0})
    assert not Conditions().active and Conditions(actuator_delay=1).active
    assert Conditions.encoder(1024, 0.005).speed_quantum == pytest.approx(2 * np.pi / (1024 * 0.005))


def test_randomised_levels_lie_between_zero_and_the_level():
    st = _state(Conditions(speed_noise=1.0, measurement_delay=2, actuator_delay=1, randomize=True), n=500)
    assert 0.0 <= st.noise[:, 0].min() and st.noise[:, 0].max() <= 1.0 and st.noise[:, 0].std() > 0.2
    assert set(st.m_delay.tolist()) == {0, 1, 2} and set(st.a_delay.tolist()) == {0, 1}


def test_episode_keys_hash_every_draw_and_uniforms_cover_the_unit_interval():
    u = np.random.default_rng(2).random((1000, 16))
    k = episode_keys(u)
    assert len(set(k.tolist())) == 1000
    v = u.copy()
    v[:, 15] = np.nextafter(v[:, 15], 2.0)  # one bit of the last draw changes every key
    assert not np.any(episode_keys(v) == k)
    assert np.array_equal(episode_keys(u[:7]), k[:7])  # a row's key does not depend on its batch
    x = uniform(k, 3)
    assert 0.0 <= x.min() and x.max() < 1.0 and abs(x.mean() - 0.5) < 0.03
    assert abs(np.corrcoef(uniform(k, 3), uniform(k, 4))[0, 1]) < 0.1
