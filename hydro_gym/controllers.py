"""The controller protocol, and the one loop that runs any controller through HydroSpeed envs.

A controller answers stable-baselines3's ``predict`` and forgets its memory on ``reset``::

    action, state = controller.predict(obs, state=None, episode_start=None, deterministic=True)
    controller.reset(mask=None)          # mask: bool (N,), the batch rows to forget; None: all

Observations come one row per plant (``(N, OBS_SIZE)`` from a vector env, ``(OBS_SIZE,)`` from a
single env); actions are the normalised voltage, ``(N, 1)`` or ``(1,)``. SB3 models need no
``reset`` (their recurrent state travels through ``state``); :func:`rollout` accepts a controller
without one, and one whose ``reset`` takes no mask (the older signature).

:class:`BatchController` is the one implementation of that protocol: it owns ``predict`` and
``reset`` (single and batch shapes, ``episode_start``, volts to the normalised action through the
task's ``max_voltage``, the clip, float32), and a controller implements only its law
(:meth:`BatchController.voltage` on decoded signals, or :meth:`BatchController.act` for one that
composes normalised actions) and its memory (:meth:`BatchController._resize`,
:meth:`BatchController._forget`). A controller that identifies its plant publishes what it
believes as a :class:`PlantEstimate` (:meth:`BatchController.estimate`).

A controller that is allowed to know the plant (the model-predictive oracle) may also define
``set_plants(pump_speed, bulk_modulus)``: :func:`rollout` calls it after every reset with the
episodes' true pump speeds [rad/s] and bulk moduli [Pa], arrays of shape ``(N,)``, and again after every
step where a running episode's pump speed moved (a drifting prime mover), so it knows the plant of now.

A controller that plans ahead may define ``set_references(refs)``: with ``rollout(..., preview=True)``
it is called after every reset with a list of ``N`` entries, the reference of each episode as a
callable of the episode time [s] returning rad/s (the reset option ``reference`` if it is callable,
a constant function of its value otherwise, None for an episode without that option). Without
``preview`` it is never called. Nothing else is called, so a PID baseline and a trained agent are
indistinguishable to the loop.

:func:`rollout` runs one episode per sub-env of a vector env (or one episode of a single env)
and returns the time series; :func:`evaluate` adds :func:`hydro_gym.metrics.episode_metrics`.
"""

from __future__ import annotations

import inspect
import time
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any, Protocol, overload, runtime_checkable

import gymnasium as gym
import numpy as np
import numpy.typing as npt
from gymnasium.vector import AsyncVectorEnv, SyncVectorEnv, VectorEnv

from hydro_gym.dynamics import coefficient_rows
from hydro_gym.envs.spec import OBS_SIZE, STATE_SIGNALS, decode
from hydro_gym.metrics import episode_metrics
from hydro_gym.params import PlantParams

__all__ = [
    "Controller",
    "BatchController",
    "PlantEstimate",
    "rollout",
    "evaluate",
    "reset_controller",
    "SERIES_STATE_KEYS",
    "SERIES_INPUT_KEYS",
]

FloatArray = npt.NDArray[np.float64]
Series = dict[str, FloatArray]

#: Signals sampled at ``time[k]`` (the env's ``info`` after reset and after each step).
SERIES_STATE_KEYS = (*STATE_SIGNALS, "reference")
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


@dataclass(frozen=True, eq=False)
class PlantEstimate:
    """What a controller believes about each plant it controls, one row per plant (a snapshot, not a view).

    The estimated plant is ``base_params`` with its pump speed and bulk modulus replaced, under the
    load torque; ``std`` is the standard deviation of each estimate (same units, same order), and
    ``prior``/``prior_std`` are where the estimate starts and how far it may move (the identifier's
    prior), so a consumer can centre and scale it.

    Attributes:
        pump_speed_rad_s: ``(n,)`` pump speed [rad/s].
        bulk_modulus_gpa: ``(n,)`` bulk modulus [GPa] (the identifier's unit: it keeps the three of a size).
        load_torque_nm: ``(n,)`` load torque [N m].
        std: ``(n, 3)`` standard deviations of (pump speed, bulk modulus, load), same units.
        prior: ``(3,)`` the estimate at an episode start (same order and units).
        prior_std: ``(3,)`` the prior's standard deviations (0 for a quantity not estimated).
        base_params: the plant every other parameter comes from.
    """

    pump_speed_rad_s: npt.NDArray[np.float64]
    bulk_modulus_gpa: npt.NDArray[np.float64]
    load_torque_nm: npt.NDArray[np.float64]
    std: npt.NDArray[np.float64]
    prior: npt.NDArray[np.float64]
    prior_std: npt.NDArray[np.float64]
    base_params: PlantParams

    @property
    def n(self) -> int:
        """How many plants."""
        return int(self.pump_speed_rad_s.shape[0])

    @property
    def theta(self) -> npt.NDArray[np.float64]:
        """``(n, 3)``: pump speed [rad/s], bulk modulus [GPa], load [N m] of each plant."""
        return np.stack([self.pump_speed_rad_s, self.bulk_modulus_gpa, self.load_torque_nm], axis=1)

    def coefficient_rows(self, rows: npt.ArrayLike | None = None) -> npt.NDArray[np.float64]:
        """Kernel coefficient rows (:func:`hydro_gym.dynamics.coefficient_rows`) of the plants ``rows`` (all: None)."""
        idx = slice(None) if rows is None else np.asarray(rows)
        return coefficient_rows(self.base_params, self.pump_speed_rad_s[idx], self.bulk_modulus_gpa[idx] * 1e9)


class BatchController:
    """The controller protocol, written once: a subclass implements its law and its memory, nothing else.

    ``predict(observation, state=None, episode_start=None, deterministic=True) -> (action, state)`` takes
    one observation ``(OBS_SIZE,)`` or a batch ``(N, OBS_SIZE)`` (wider rows for a controller whose
    :attr:`obs_width` says so); resizes the memory when ``N`` changes (:meth:`_resize`); forgets the rows
    where ``episode_start`` is true (:meth:`_forget`); asks the law for the batch's actions
    (:meth:`act`, by default :meth:`voltage` of the decoded signals divided by :attr:`max_voltage`);
    clips them to [-1, 1] and returns float32 of shape ``(N, k)`` (``(k,)`` for one observation; ``k``
    is 1 but for a composite action). ``state`` is passed back unchanged (the memory lives in the
    controller, one row per plant).

    ``reset(mask=None)`` forgets every row (None) or the rows where ``mask`` is true; a mask of a
    new length starts that many fresh rows.

    Hooks (override what the controller has):
        voltage(signals) -> volts ``(N,)``: the law of a voltage controller, on
            :func:`hydro_gym.envs.spec.decode`'s SI signals; it needs :attr:`max_voltage`.
        act(obs, deterministic) -> normalised actions ``(N,)`` or ``(N, k)``: the law of a controller
            that composes actions (a wrapper around another controller, a policy).
        _resize(n): fresh memory for ``n`` rows (default: ``_forget(None)``).
        _forget(mask): forget the rows where ``mask`` is true; ``None``: all of them (default: nothing).
        estimate() -> :class:`PlantEstimate` or None: what the controller believes about the plants.

    Attributes:
        n: the number of rows the memory holds (0 before the first batch).
        max_voltage: the task's voltage scale [V], ``action = volts / max_voltage`` (set by a voltage
            controller from its task; deliberately no default).
        obs_width: the row width ``predict`` requires (None: at least ``OBS_SIZE``).
    """

    n: int = 0
    max_voltage: float
    obs_width: int | None = OBS_SIZE

    def voltage(self, signals: Mapping[str, npt.NDArray[np.float64]]) -> npt.NDArray[np.float64]:
        """The DC-motor voltage [V] of each row for the decoded signals (keys of ``decode``)."""
        raise NotImplementedError(f"{type(self).__name__} implements neither voltage() nor act()")

    def act(self, obs: npt.NDArray[Any], deterministic: bool = True) -> npt.ArrayLike:
        """Normalised actions for the observation rows ``obs (N, width)``: :meth:`voltage` / :attr:`max_voltage`."""
        return np.asarray(self.voltage(decode(obs)), dtype=np.float64) / self.max_voltage

    def estimate(self) -> PlantEstimate | None:
        """The controller's estimate of the plants, or None if it identifies nothing."""
        return None

    def _resize(self, n: int) -> None:
        """Fresh memory for ``n`` rows."""
        self._forget(None)

    def _forget(self, mask: npt.NDArray[np.bool_] | None) -> None:
        """Forget the rows where ``mask`` is true (None: every row)."""

    def _rows(self, n: int) -> None:
        if n != self.n:
            self.n = n
            self._resize(n)

    def reset(self, mask: npt.ArrayLike | None = None) -> None:
        """Forget the memory of every row (``mask`` None) or of the rows where ``mask`` is true."""
        if mask is None:
            self._forget(None)
            return
        m = np.asarray(mask, dtype=np.bool_).reshape(-1)
        self._rows(m.size)  # a batch of another size: every row starts fresh
        if m.any():
            self._forget(m)

    def predict(
        self,
        observation: npt.ArrayLike,
        state: Any = None,
        episode_start: npt.ArrayLike | None = None,
        deterministic: bool = True,
    ) -> tuple[npt.NDArray[np.float32], Any]:
        """The normalised action(s) for one observation or a batch (see the class docstring)."""
        obs = np.asarray(observation)
        width = obs.shape[-1] if obs.ndim else 0
        ok = width == self.obs_width if self.obs_width is not None else width >= OBS_SIZE
        if obs.ndim not in (1, 2) or not ok:
            want = self.obs_width if self.obs_width is not None else f">= {OBS_SIZE}"
            raise ValueError(f"observation must have shape (N, {want}) or ({want},), got {obs.shape}")
        batch = obs.reshape(-1, width)
        n = batch.shape[0]
        self._rows(n)
        if episode_start is not None:
            starts = np.broadcast_to(np.asarray(episode_start, dtype=np.bool_).reshape(-1), (n,))
            if starts.any():
                self._forget(np.array(starts))
        action = np.clip(np.asarray(self.act(batch, deterministic), dtype=np.float64), -1.0, 1.0).astype(np.float32)
        action = action.reshape(n, -1)
        return (action.reshape(-1) if obs.ndim == 1 else action), state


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


class _Constant:
    """A constant reference profile: ``value`` [rad/s] at every time."""

    def __init__(self, value: float) -> None:
        self.value = value

    def __call__(self, t: float) -> float:
        return self.value


def _reference_profile(options: Mapping[str, Any] | None) -> Any:
    """An episode's reference as a callable of time (None without a ``reference`` option)."""
    ref = None if options is None else options.get("reference")
    if ref is None or callable(ref):
        return ref
    return _Constant(float(ref))


@overload
def rollout(
    env: VectorEnv,
    controller: Any,
    seed: int | Sequence[int | None] | None = ...,
    options: Mapping[str, Any] | Sequence[Mapping[str, Any] | None] | None = ...,
    *,
    deterministic: bool = ...,
    max_steps: int | None = ...,
    preview: bool = ...,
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
    preview: bool = ...,
) -> Series: ...


def rollout(
    env: gym.Env | VectorEnv,
    controller: Any,
    seed: int | Sequence[int | None] | None = None,
    options: Mapping[str, Any] | Sequence[Mapping[str, Any] | None] | None = None,
    *,
    deterministic: bool = True,
    max_steps: int | None = None,
    preview: bool = False,
) -> Series | list[Series]:
    """Run one episode per sub-env of ``controller`` in ``env`` and return the time series.

    The controller is reset (all rows), then told the plants if it has ``set_plants`` (again after every step
    where the pump speed of an episode still running moved: a drifting prime mover; and, with
    ``preview``, the references' futures if it has ``set_references``); it sees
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
        preview: hand the controller each episode's reference profile (``set_references``, if it has it).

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
    told: tuple[FloatArray, FloatArray] | None = None
    if callable(set_plants):
        told = (np.asarray(info["pump_speed"], dtype=np.float64), np.asarray(info["bulk_modulus"], dtype=np.float64))
        set_plants(*told)
    set_references = getattr(controller, "set_references", None)
    if preview and callable(set_references):
        set_references([_reference_profile(o) for o in opts])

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
        if told is not None and "pump_speed" in info:  # a drifting pump: told to the plant-aware controller
            pump = np.where(alive, np.asarray(info["pump_speed"], dtype=np.float64), told[0])
            if not np.array_equal(pump, told[0]) and callable(set_plants):
                told = (pump, told[1])
                set_plants(*told)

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
