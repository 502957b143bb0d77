"""The env's edges: a step after the end warns once, finite huge actions are clipped (only NaN / inf refused),
``initial_state`` is checked against the swashplate stop and the observation box. Valid input is unchanged
(tests/test_env.py, test_v1.py and test_vector_env.py pin it bit for bit)."""

from __future__ import annotations

import math
import warnings

import gymnasium as gym
import numpy as np
import pytest

import hydro_gym  # noqa: F401
from hydro_gym.envs.vector import HydroSpeedVectorEnv

REST = [0.0] * 5


def _single(**kw: object) -> gym.Env:
    return gym.make("HydroSpeed-v1", episode_seconds=0.05, **kw).unwrapped


def test_a_step_after_the_end_warns_once_per_episode() -> None:
    """Reproduction: the single env kept stepping after truncation without a warning."""
    env = _single()
    env.reset(seed=0)
    truncated = False
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # no warning inside the episode
        while not truncated:
            _, _, _, truncated, _ = env.step(np.array([0.1], np.float32))
    with pytest.warns(UserWarning, match="after the episode returned terminated or truncated") as rec:
        env.step(np.array([0.1], np.float32))
        env.step(np.array([0.1], np.float32))
    assert len([w for w in rec if "after the episode" in str(w.message)]) == 1  # once
    env.reset(seed=1)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        env.step(np.array([0.1], np.float32))  # a new episode: no warning
    truncated = False
    while not truncated:
        _, _, _, truncated, _ = env.step(np.array([0.1], np.float32))
    with pytest.warns(UserWarning, match="after the episode"):
        env.step(np.array([0.1], np.float32))  # and again once in the next one


@pytest.mark.parametrize("huge", [1e308, -1e308, 3e38])
def test_finite_huge_actions_are_clipped_like_any_out_of_range_one(huge: float) -> None:
    """Reproduction: the vector env called a finite 1e308 action "not finite" (its sum overflowed)."""
    venv, ref = HydroSpeedVectorEnv(3), HydroSpeedVectorEnv(3)
    venv.reset(seed=0, options={"reference": 50.0, "initial_state": REST})
    ref.reset(seed=0, options={"reference": 50.0, "initial_state": REST})
    for _ in range(3):
        obs, r, *_ = venv.step(np.full((3, 1), huge))
        obs_ref, r_ref, *_ = ref.step(np.full((3, 1), math.copysign(1.0, huge)))
        assert np.array_equal(obs, obs_ref) and np.array_equal(r, r_ref)
    env, env_ref = _single(), _single()
    env.reset(seed=0)
    env_ref.reset(seed=0)
    assert np.array_equal(env.step(np.array([huge]))[0], env_ref.step(np.array([math.copysign(1.0, huge)]))[0])


@pytest.mark.parametrize("bad", [math.nan, math.inf, -math.inf])
def test_non_finite_actions_are_refused(bad: float) -> None:
    venv = HydroSpeedVectorEnv(2)
    venv.reset(seed=0)
    with pytest.raises(ValueError, match="action must be finite"):
        venv.step(np.array([[0.5], [bad]]))
    with pytest.raises(ValueError, match="action must be finite"):
        venv.step(np.array([[1e308], [bad]]))  # the slow path too
    env = _single()
    env.reset(seed=0)
    with pytest.raises(ValueError, match="action must be finite"):
        env.step(np.array([bad]))


@pytest.mark.parametrize(
    ("x0", "needle"),
    [
        ([0.0, 0.0, 10.0, 0.0, 0.0], "swash_angle = 10.0 rad is beyond the swashplate stop +-0.261799 rad"),
        ([0.0, 0.0, -0.27, 0.0, 0.0], "swash_angle = -0.27 rad is beyond the swashplate stop"),
        ([31.0, 0.0, 0.0, 0.0, 0.0], "current = 31.0 A is outside the observation box +-30 A"),
        ([0.0, -101.0, 0.0, 0.0, 0.0], "swash_speed = -101.0 rad/s is outside the observation box +-100 rad/s"),
        ([0.0, 0.0, 0.0, 6e7, 0.0], "pressure = 60000000.0 Pa is outside the observation box +-5e+07 Pa"),
        ([0.0, 0.0, 0.0, 0.0, 1300.0], "motor_speed = 1300.0 rad/s is outside the observation box +-1200 rad/s"),
    ],
)
def test_initial_state_outside_the_stop_or_the_box_names_the_signal(x0: list[float], needle: str) -> None:
    """Reproduction: initial_state accepted a swashplate angle of 10 rad."""
    for env in (_single(), HydroSpeedVectorEnv(2)):
        with pytest.raises(ValueError, match="options\\['initial_state'\\] ") as exc:
            env.reset(seed=0, options={"initial_state": x0})
        assert needle in str(exc.value) and len(str(exc.value).splitlines()) == 1


def test_initial_state_at_the_stop_and_the_box_edges_is_accepted() -> None:
    env = _single()
    stop = math.radians(15.0)
    for x0 in ([0.0, 0.0, stop, 0.0, 0.0], [-30.0, 100.0, -stop, 5e7, -1200.0]):
        obs, info = env.reset(seed=0, options={"initial_state": x0})
        assert info["swash_angle"] == x0[2] and np.all(np.abs(obs) <= 10.0)
