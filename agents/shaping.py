"""Reward shaping used in training only (the benchmark scores the env's plain metrics).

:class:`TimeWeightedError` adds ``-w (t / T) min(|e| / S, 2)`` to the env's reward, an ITAE-like
term: the env's ``|e|`` penalty is flat in time, so a settled speed offset of 1 rad/s costs as much
per step as 1 rad/s during the transient, while ITAE (the benchmark's headline number) weights the
late error by ``t``. The observation carries no time, so the policy cannot game the weight; it only
learns that the settled error matters more.
"""

from __future__ import annotations

from typing import Any

import gymnasium
import numpy as np
from stable_baselines3.common.vec_env import VecEnv, VecEnvWrapper

from hydro_gym.envs.spec import SPEED_SCALE

__all__ = ["TimeWeightedError", "VecTimeWeightedError"]


class TimeWeightedError(gymnasium.Wrapper):
    """Add ``-weight (t / episode_seconds) min(|reference - speed| / SPEED_SCALE, 2)`` to the reward."""

    def __init__(self, env: gymnasium.Env, weight: float, episode_seconds: float = 2.0) -> None:
        super().__init__(env)
        self.weight = float(weight)
        self.episode_seconds = float(episode_seconds)

    def step(self, action: Any) -> tuple[Any, float, bool, bool, dict[str, Any]]:
        obs, reward, terminated, truncated, info = self.env.step(action)
        e = abs(float(info["reference"]) - float(info["motor_speed"])) / SPEED_SCALE
        frac = float(info["time"]) / self.episode_seconds
        return obs, float(reward) - self.weight * frac * min(e, 2.0), terminated, truncated, info


class VecTimeWeightedError(VecEnvWrapper):
    """:class:`TimeWeightedError` on a batched VecEnv (``--vec native``), from each env's ``info``.

    The term uses the info of the step that produced the reward; for an env that just auto-reset, SB3's
    VecEnv semantics keep the finished episode's last info, so the term belongs to the right episode.
    """

    def __init__(self, venv: VecEnv, weight: float, episode_seconds: float = 2.0) -> None:
        super().__init__(venv)
        self.weight = float(weight)
        self.episode_seconds = float(episode_seconds)

    def reset(self) -> Any:
        return self.venv.reset()

    def step_wait(self) -> Any:
        obs, rewards, dones, infos = self.venv.step_wait()
        rewards = np.asarray(rewards, dtype=np.float32).copy()
        for i, info in enumerate(infos):
            e = abs(float(info["reference"]) - float(info["motor_speed"])) / SPEED_SCALE
            rewards[i] -= self.weight * float(info["time"]) / self.episode_seconds * min(e, 2.0)
        return obs, rewards, dones, infos
