"""The controller protocol, and the loop that runs any controller through a HydroSpeed env.

A controller is anything with stable-baselines3's ``predict``::

    action, state = controller.predict(obs, state=None, episode_start=None, deterministic=True)

and, optionally, ``reset()`` to forget its memory between episodes (the PID baselines have one;
SB3 models do not and need none, their recurrent state travels through ``state``). The loop
below calls nothing else, so a PID baseline and a trained agent are indistinguishable to it.

:func:`rollout` runs one episode and returns its time series; :func:`evaluate` adds the
metrics of :func:`hydro_gym.metrics.episode_metrics`.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any, Protocol, runtime_checkable

import gymnasium as gym
import numpy as np
import numpy.typing as npt

from hydro_gym.metrics import episode_metrics

__all__ = ["Controller", "rollout", "evaluate", "SERIES_STATE_KEYS", "SERIES_INPUT_KEYS"]

#: Signals sampled at ``time[k]`` (the env's ``info`` after reset and after each step).
SERIES_STATE_KEYS = ("current", "swash_speed", "swash_angle", "pressure", "motor_speed", "reference")
#: Inputs held over ``[time[k], time[k+1]]`` (the ``info`` of the step that applied them).
SERIES_INPUT_KEYS = ("voltage", "load_torque")


@runtime_checkable
class Controller(Protocol):
    """What :func:`rollout` needs from a controller: SB3's ``predict``."""

    def predict(
        self,
        observation: Any,
        state: Any = None,
        episode_start: Any = None,
        deterministic: bool = True,
    ) -> tuple[Any, Any]:
        """The action for ``observation``, and the (recurrent) state to pass back next time."""
        ...


def rollout(
    env: gym.Env,
    controller: Any,
    seed: int | None = None,
    options: Mapping[str, Any] | None = None,
    *,
    deterministic: bool = True,
    max_steps: int | None = None,
) -> dict[str, npt.NDArray[np.float64]]:
    """Run one episode of ``controller`` in ``env`` and return its time series.

    The controller's ``reset()`` is called first if it has one; it then sees every observation
    through ``predict``, with ``episode_start`` true on the first step. The episode ends on
    termination or truncation (or after ``max_steps``).

    Args:
        env: a single HydroSpeed env (wrapped or not).
        controller: anything with ``predict(obs, state, episode_start, deterministic)``.
        seed: passed to ``env.reset``.
        options: passed to ``env.reset`` (``reference``, ``load_torque``, ``initial_state``, ...).
        deterministic: passed to ``predict``.
        max_steps: stop after this many steps at the latest.

    Returns:
        Arrays of length ``n + 1`` for an episode of ``n`` steps: ``time`` [s] and the signals of
        :data:`SERIES_STATE_KEYS` at ``time[k]`` (SI, from ``info``); the inputs of
        :data:`SERIES_INPUT_KEYS` and ``action`` applied over ``[time[k], time[k+1]]`` (the last
        entry repeats the one before); ``reward[k]`` earned by the step from ``time[k]`` (last
        entry 0); and ``terminated`` (1.0 if the episode ended on a fault).
    """
    reset = getattr(controller, "reset", None)
    if callable(reset):
        reset()
    obs, info = env.reset(seed=seed, options=dict(options) if options is not None else None)
    infos = [info]
    actions: list[float] = []
    rewards: list[float] = []
    state: Any = None
    episode_start = np.ones((1,), dtype=bool)
    terminated = truncated = False
    while not (terminated or truncated):
        action, state = controller.predict(obs, state=state, episode_start=episode_start, deterministic=deterministic)
        episode_start = np.zeros((1,), dtype=bool)
        obs, reward, terminated, truncated, info = env.step(action)
        infos.append(info)
        actions.append(float(np.clip(np.asarray(action, dtype=np.float64).reshape(-1)[0], -1.0, 1.0)))
        rewards.append(float(reward))
        if max_steps is not None and len(actions) >= max_steps:
            break
    out: dict[str, npt.NDArray[np.float64]] = {"time": np.array([float(i["time"]) for i in infos])}
    for key in SERIES_STATE_KEYS:
        out[key] = np.array([float(i[key]) for i in infos])
    for key in SERIES_INPUT_KEYS:
        held = [float(i[key]) for i in infos[1:]]
        out[key] = np.array(held + held[-1:]) if held else np.array([float(infos[0][key])])
    out["action"] = np.array(actions + actions[-1:]) if actions else np.zeros(1)
    out["reward"] = np.array(rewards + [0.0])
    out["terminated"] = np.array([float(terminated)])
    return out


def evaluate(
    env: gym.Env,
    controller: Any,
    seed: int | None = None,
    options: Mapping[str, Any] | None = None,
    *,
    t_step: float = 0.0,
    t_end: float | None = None,
    y0: float | None = None,
    load_on: float | None = None,
    load_end: float | None = None,
    deterministic: bool = True,
) -> tuple[dict[str, npt.NDArray[np.float64]], dict[str, float]]:
    """One :func:`rollout` and its :func:`hydro_gym.metrics.episode_metrics`.

    The step metrics are those of a set-value step at ``t_step`` (measured to ``t_end``);
    ``load_on``/``load_end`` add the load-pulse metrics. The returned metrics also hold the
    episode's ``return`` (sum of rewards).

    Returns:
        ``(series, metrics)``.
    """
    series = rollout(env, controller, seed=seed, options=options, deterministic=deterministic)
    metrics = episode_metrics(series, t_step=t_step, t_end=t_end, y0=y0, load_on=load_on, load_end=load_end)
    metrics["return"] = float(np.sum(series["reward"]))
    return series, metrics
