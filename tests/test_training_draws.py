"""The training draws of moving references (ramps, sines): ``moving_reference_prob``.

Off by default (the 16 draws per episode of every registered id are unchanged: the v0/v1 fingerprints in
tests/test_env.py and tests/test_real_drive.py hold them); on, an episode consumes 23 numbers (column 16 unused),
and the reference follows from them as computed here by hand, so the shipped agents' training draws are pinned.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from gymnasium.utils import seeding

from hydro_gym.envs.hydro_speed import HydroSpeedEnv

DT = 0.005


def _draws(seed: int, width: int) -> np.ndarray:
    rng, _ = seeding.np_random(seed)
    return rng.random(width)


def _references(env: HydroSpeedEnv, seed: int, steps: int) -> np.ndarray:
    _, info = env.reset(seed=seed)
    refs = [info["reference"]]
    for _ in range(steps):
        _, _, _, _, info = env.step(np.zeros(1, dtype=np.float32))
        refs.append(info["reference"])
    return np.array(refs)


def _find_seed(kind_low: bool) -> int:
    """A seed whose episode moves (u[17] < 1) and is a ramp (u[18] < 0.5) or a sine."""
    for seed in range(1000):
        u = _draws(seed, 23)
        if (u[18] < 0.5) == kind_low:
            return seed
    raise AssertionError("no seed found")


def test_a_ramp_goes_from_the_starting_speed_to_the_reference_in_the_drawn_time():
    seed = _find_seed(kind_low=True)
    u = _draws(seed, 23)
    env = HydroSpeedEnv(moving_reference_prob=1.0, moving_start_prob=0.0, load_prob=0.0)
    refs = _references(env, seed, 399)
    target = (-1.0 if u[3] < 0.5 else 1.0) * (20.0 + 60.0 * u[2])
    length = 0.2 + 1.3 * u[19]
    t = np.arange(400) * DT
    expected = np.where(t >= length, target, 0.0 + (target - 0.0) * (t / length))  # from rest
    np.testing.assert_allclose(refs, expected, rtol=0, atol=1e-12)
    assert refs[-1] == target  # no step change on a moving episode, whatever u[7] says


def test_a_sine_follows_its_drawn_amplitude_frequency_and_phase():
    seed = _find_seed(kind_low=False)
    u = _draws(seed, 23)
    env = HydroSpeedEnv(moving_reference_prob=1.0, moving_start_prob=0.0, load_prob=0.0)
    refs = _references(env, seed, 399)
    sign = -1.0 if u[3] < 0.5 else 1.0
    amp = 80.0 * (0.05 + 0.35 * u[20])
    centre = sign * min(max(20.0 + 60.0 * u[2], amp), max(amp, 80.0 - amp))
    omega = 2.0 * math.pi * (0.1 + 0.9 * u[21])
    t = np.arange(400) * DT
    expected = centre + amp * np.sin(omega * t + 2.0 * math.pi * u[22])
    np.testing.assert_allclose(refs, expected, rtol=0, atol=1e-12)
    assert np.all(np.abs(refs) <= 80.0 + 1e-9) and np.all(np.sign(refs) == sign)


def test_moving_reference_prob_zero_keeps_the_steps_and_the_16_draws():
    a = HydroSpeedEnv()
    b = HydroSpeedEnv(moving_reference_prob=0.0)
    for seed in range(5):
        np.testing.assert_array_equal(_references(a, seed, 399), _references(b, seed, 399))
    rng, _ = seeding.np_random(7)
    a.reset(seed=7)
    rng.random(16)
    assert a.np_random.random() == rng.random()  # the env drew exactly 16 numbers


def test_steps_ramps_and_sines_all_come_up():
    """moving_reference_prob 0.6: over 40 episodes, steps, ramps and sines each come up (the vector env's row equals
    this env bit for bit with both draws on: tests/test_vector_env.py)."""
    env = HydroSpeedEnv(moving_reference_prob=0.6, episode_seconds=0.01)
    kinds = []
    for seed in range(40):
        env.reset(seed=seed)
        kinds.append(int(env._task.motion[0]))
    assert set(kinds) == {0, 1, 2}
    assert 0.3 < kinds.count(0) / 40 < 0.55  # 40 % drawn steps


def test_bad_values_name_the_keyword():
    with pytest.raises(ValueError, match="moving_reference_prob"):
        HydroSpeedEnv(moving_reference_prob=1.5)
    with pytest.raises(ValueError, match="unknown HydroSpeed keyword"):
        HydroSpeedEnv(barrel_torque_range=(0.0, 3.0))  # the experiment's keyword is not the product's
