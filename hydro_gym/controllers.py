"""The controller protocol, and the one loop that runs any controller through HydroSpeed envs.

A controller answers stable-baselines3's ``predict`` and forgets its memory on ``reset``::

    action, state = controller.predict(obs, state=None, episode_start=None, deterministic=True)
    controller.reset(mask=None)          # mask: bool (N,), the batch rows to forget; None: all

Observations come one row per plant (``(N, OBS_SIZE)`` from a vector env, ``(OBS_SIZE,)`` from a
single env); actions are the normalised voltage, ``(N, 1)`` or ``(1,)``. SB3 models need no
``reset`` (their recurrent state travels through ``state``); :func:`rollout` accepts a controller
without one, and one whose ``reset`` takes no mask (the older signature).

A controller that is allowed to know the plant (the model-predictive oracle) may also define
``set_plants(pump_speed, bulk_modulus)``: :func:`rollout` calls it after every reset with the
episodes' true pump speeds [rad/s] and bulk moduli [Pa], arrays of shape ``(N,)``. Nothing else
is called, so a PID baseline and a trained agent are indistinguishable to the loop.

:func:`rollout` runs one episode per sub-env of a vector env (or one episode of a single env)
and returns the time series; :func:`evaluate` adds :func:`hydro_gym.metrics.episode_metrics`.
"""

from __future__ import annotations

import inspect
import time
from collections.abc import Mapping, Sequence
from typing import Any, Protocol, overload, runtime_checkable

import gymnasium as gym
import numpy as np
import numpy.typing as npt
from gymnasium.vector import AsyncVectorEnv, SyncVectorEnv, VectorEnv

from hydro_gym.metrics import episode_metrics

__all__ = [
    "Controller",
    "rollout",
    "evaluate",
    "reset_controller",
    "SERIES_STATE_KEYS",
    "SERIES_INPUT_KEYS",
]

FloatArray = npt.NDArray[np.float64]
Series = dict[str, FloatArray]

#: Signals sampled at ``time[k]`` (the env's ``info`` after reset and after each step).
SERIES_STATE_KEYS = ("current", "swash_speed", "swash_angle", "pressure", "motor_speed", "reference")
#: Inputs held over ``[time[k], time[k+1]]`` (the ``info`` of the step that applied them).
SERIES_INPUT_KEYS = ("voltage", "load_torque")
_INFO_KEYS = ("time", *SERIES_STATE_KEYS, *SERIES_INPUT_KEYS)
_RESET_INFO_KEYS = (*_INFO_KEYS, "pump_speed", "bulk_modulus")


@runtime_checkable
class Controller(Protocol):
    """What :func:`rollout` needs from a controller: SB3's ``predict`` and ``reset(mask)``."""

    def predict(
        self,
        observation: Any,
        state: Any = None,
        episode_start: Any = None,
        deterministic: bool = True,
    ) -> tuple[Any, Any]:
        """The action for ``observation``, and the (recurrent) state to pass back next time."""
        ...

    def reset(self, mask: Any = None) -> None:
        """Forget the memory of the batch rows where ``mask`` is true (all rows for None)."""
        ...


def reset_controller(controller: Any, mask: npt.NDArray[np.bool_] | None = None) -> None:
    """Call ``controller.reset(mask)``; ``reset()`` if it takes no argument; nothing if it has none."""
    reset = getattr(controller, "reset", None)
    if not callable(reset):
        return
    try:
        takes_mask = len(inspect.signature(reset).parameters) > 0
    except (TypeError, ValueError):  # builtins without a signature
        takes_mask = True
    if takes_mask:
        reset(mask)
    else:
        reset()


class _SingleAsBatch:
    """A single env seen as a vector env of one (the loop below is written once, for batches)."""

    num_envs = 1

    def __init__(self, env: gym.Env) -> None:
        self.env = env

    def reset(self, seed: int | None, options: Mapping[str, Any] | None) -> tuple[Any, dict[str, Any]]:
        obs, info = self.env.reset(seed=seed, options=dict(options) if options is not None else None)
        return obs, {k: np.array([float(info[k])]) for k in _RESET_INFO_KEYS if k in info}

    def step(self, action: Any) -> tuple[Any, FloatArray, npt.NDArray[np.bool_], npt.NDArray[np.bool_], dict[str, Any]]:
        obs, reward, terminated, truncated, info = self.env.step(action)
        info_b = {k: np.array([float(info[k])]) for k in _INFO_KEYS}
        return obs, np.array([float(reward)]), np.array([bool(terminated)]), np.array([bool(truncated)]), info_b


def _reset_vector(
    env: VectorEnv, seeds: Sequence[int | None], options: Sequence[Mapping[str, Any] | None], per_row: bool
) -> tuple[Any, dict[str, Any]]:
    """Reset sub-env ``i`` with ``seeds[i]`` and ``options[i]``.

    A vector env applies one options dict to every row it resets, so rows with their own options
    are reset one by one through ``options["reset_mask"]`` after a first reset of all rows (row
    0's seed and options), and the info of each row is taken from the reset that set it. A seeded
    reset of one row draws exactly what a single env seeded alike draws, so row ``i`` sees the
    episode ``HydroSpeedEnv.reset(seed=seeds[i], options=options[i])`` would.
    ``HydroSpeedVectorEnv`` takes one integer seed per reset; Gymnasium's sync and async vector
    envs take a list (an integer ``s`` would seed row ``j`` with ``s + j``).
    """
    n = env.num_envs
    seed_lists = isinstance(env.unwrapped, (SyncVectorEnv, AsyncVectorEnv))
    same = not per_row and all(o is options[0] for o in options)

    def seed_for(i: int | None) -> Any:
        if i is None:  # the first reset, of every row
            return list(seeds) if seed_lists and per_row else seeds[0]
        if not per_row:  # one seed for the env: later rows continue its random stream
            return None
        return [seeds[i] if j == i else None for j in range(n)] if seed_lists else seeds[i]

    obs, info = env.reset(seed=seed_for(None), options=dict(options[0]) if options[0] is not None else None)
    if same or n == 1:
        return obs, info
    acc = {k: np.array(v, dtype=np.float64, copy=True) for k, v in info.items() if k in _RESET_INFO_KEYS}
    for i in range(1, n):
        if seed_lists and per_row and options[i] is options[0]:
            continue  # already reset with its own seed and these options
        mask = np.zeros(n, dtype=np.bool_)
        mask[i] = True
        obs, info = env.reset(seed=seed_for(i), options={**(options[i] or {}), "reset_mask": mask})
        for k in acc:
            acc[k][i] = float(np.asarray(info[k])[i])
    return obs, acc


@overload
def rollout(
    env: VectorEnv,
    controller: Any,
    seed: int | Sequence[int | None] | None = ...,
    options: Mapping[str, Any] | Sequence[Mapping[str, Any] | None] | None = ...,
    *,
    deterministic: bool = ...,
    max_steps: int | None = ...,
) -> list[Series]: ...


@overload
def rollout(
    env: gym.Env,
    controller: Any,
    seed: int | Sequence[int | None] | None = ...,
    options: Mapping[str, Any] | Sequence[Mapping[str, Any] | None] | None = ...,
    *,
    deterministic: bool = ...,
    max_steps: int | None = ...,
) -> Series: ...


def rollout(
    env: gym.Env | VectorEnv,
    controller: Any,
    seed: int | Sequence[int | None] | None = None,
    options: Mapping[str, Any] | Sequence[Mapping[str, Any] | None] | None = None,
    *,
    deterministic: bool = True,
    max_steps: int | None = None,
) -> Series | list[Series]:
    """Run one episode per sub-env of ``controller`` in ``env`` and return the time series.

    The controller is reset (all rows), then told the plants if it has ``set_plants``; it sees
    the whole batch of observations in one ``predict`` call per step, with ``episode_start``
    true on the first step. Each episode ends on its termination or truncation (or after
    ``max_steps``); the loop stops when every episode has ended, and records nothing of a
    sub-env after its end (the vector env's autoreset is never observed).

    Args:
        env: a vector env of ``N`` HydroSpeed sub-envs (``HydroSpeedVectorEnv``, or
            ``gymnasium.make_vec(..., vectorization_mode="vector_entry_point")``), or a single
            HydroSpeed env (wrapped or not), which is run as a batch of one.
        controller: anything with ``predict(obs, state, episode_start, deterministic)``;
            optionally ``reset(mask=None)`` and ``set_plants(pump_speed, bulk_modulus)``.
        seed: one seed for the env (a vector env's rows then draw different episodes), or one
            per sub-env (``len == N``; row ``i`` draws what a single env seeded ``seed[i]`` draws).
        options: reset options (``reference``, ``load_torque``, ``initial_state``,
            ``pump_speed``, ``bulk_modulus``): one dict for all sub-envs, or a list of ``N``.
        deterministic: passed to ``predict``.
        max_steps: stop each episode after this many steps at the latest.

    Returns:
        For a single env one dict, for a vector env a list of ``N`` dicts, each with arrays of
        length ``n + 1`` for an episode of ``n`` steps: ``time`` [s] and the signals of
        :data:`SERIES_STATE_KEYS` at ``time[k]`` (SI, from ``info``); the inputs of
        :data:`SERIES_INPUT_KEYS` and ``action`` (clipped to [-1, 1]) applied over
        ``[time[k], time[k+1]]`` (the last entry repeats the one before); ``reward[k]`` earned
        by the step from ``time[k]`` (last entry 0); ``terminated`` (1.0 if the episode ended on
        a fault); and ``controller_ms[k]``, the wall time of the ``predict`` call of step ``k``
        per plant [ms] (a batched controller shares one call among the ``N`` plants).
    """
    single = not isinstance(env, VectorEnv)
    venv: Any = env if isinstance(env, VectorEnv) else _SingleAsBatch(env)
    n = int(venv.num_envs)
    # one seed for the vector env (its rows draw different episodes), or one per row
    seeds: list[int | None] = list(seed) if isinstance(seed, Sequence) else [seed] * n
    opts: list[Mapping[str, Any] | None] = (
        list(options) if isinstance(options, Sequence) and not isinstance(options, Mapping) else [options] * n
    )
    if len(seeds) != n or len(opts) != n:
        raise ValueError(f"give one seed and one options dict per sub-env ({n}), got {len(seeds)} and {len(opts)}")

    reset_controller(controller, None)
    if single:
        obs, info = venv.reset(seeds[0], opts[0])
    else:
        obs, info = _reset_vector(venv, seeds, opts, per_row=isinstance(seed, Sequence))
    set_plants = getattr(controller, "set_plants", None)
    if callable(set_plants):
        set_plants(np.asarray(info["pump_speed"], dtype=np.float64), np.asarray(info["bulk_modulus"], dtype=np.float64))

    rows: list[FloatArray] = [np.stack([np.asarray(info[k], dtype=np.float64) for k in _INFO_KEYS])]
    actions: list[FloatArray] = []
    rewards: list[FloatArray] = []
    alive = np.ones(n, dtype=np.bool_)
    length = np.zeros(n, dtype=np.int64)  # steps each episode took
    terminated_at = np.zeros(n, dtype=np.bool_)
    state: Any = None
    episode_start = np.ones((n,), dtype=np.bool_)
    t_ctrl: list[float] = []
    while alive.any():
        t0 = time.perf_counter()
        action, state = controller.predict(obs, state=state, episode_start=episode_start, deterministic=deterministic)
        t_ctrl.append(1e3 * (time.perf_counter() - t0) / n)
        episode_start = np.zeros((n,), dtype=np.bool_)
        # the logged action: the env's own (one per episode); a wrapper with a wider action (a residual blend's
        # (u, g)) is stepped with all of it and logged by its first column
        a = np.asarray(action, dtype=np.float64).reshape(n, -1)[:, 0]
        obs, reward, terminated, truncated, info = venv.step(action)
        rows.append(np.stack([np.asarray(info[k], dtype=np.float64) for k in _INFO_KEYS]))
        actions.append(np.clip(a, -1.0, 1.0))
        rewards.append(np.asarray(reward, dtype=np.float64).reshape(n))
        length[alive] += 1
        terminated_at |= alive & np.asarray(terminated, dtype=np.bool_)
        ended = np.asarray(terminated, dtype=np.bool_) | np.asarray(truncated, dtype=np.bool_)
        if max_steps is not None:
            ended |= length >= max_steps
        alive &= ~ended

    ms = np.array(t_ctrl)
    info_k = np.stack(rows)  # (steps + 1, keys, n)
    act = np.stack(actions) if actions else np.zeros((0, n))
    rew = np.stack(rewards) if rewards else np.zeros((0, n))
    out: list[Series] = []
    for b in range(n):
        m = int(length[b])
        s: Series = {"time": info_k[: m + 1, 0, b].copy()}
        for j, key in enumerate(SERIES_STATE_KEYS, start=1):
            s[key] = info_k[: m + 1, j, b].copy()
        for j, key in enumerate(SERIES_INPUT_KEYS, start=1 + len(SERIES_STATE_KEYS)):
            # info after a step holds the voltage that step applied, but the load from its time on
            # (the env advances its profiles after integrating), so the two come from different rows
            held = info_k[1 : m + 1, j, b] if key == "voltage" else info_k[:m, j, b]
            s[key] = np.concatenate([held, held[-1:]]) if m else info_k[:1, j, b].copy()
        s["action"] = np.concatenate([act[:m, b], act[m - 1 : m, b]]) if m else np.zeros(1)
        s["reward"] = np.concatenate([rew[:m, b], [0.0]])
        s["terminated"] = np.array([float(terminated_at[b])])
        s["controller_ms"] = np.concatenate([ms[:m], ms[m - 1 : m]]) if m else np.zeros(1)
        out.append(s)
    return out[0] if single else out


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
) -> tuple[Series, dict[str, float]]:
    """One :func:`rollout` of a single env and its :func:`hydro_gym.metrics.episode_metrics`.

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
