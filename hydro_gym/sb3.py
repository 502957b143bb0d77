"""Stable-Baselines3 ``VecEnv`` over the native :class:`~hydro_gym.envs.vector.HydroSpeedVectorEnv`.

SB3 cannot train on a Gymnasium ``VectorEnv``; its own ``DummyVecEnv`` steps one Python env per
plant. :class:`HydroSpeedVecEnv` gives SB3 the native batch (one kernel call per step for all
plants) with the semantics of ``DummyVecEnv`` over ``gymnasium.make("HydroSpeed-v0")`` envs:

* auto-reset inside :meth:`~HydroSpeedVecEnv.step_wait`: the observation returned for a finished
  env is the first observation of its next episode; the last one is in
  ``infos[i]["terminal_observation"]``, and ``infos[i]["TimeLimit.truncated"]`` is True when the
  episode was truncated (its 2 s ran out) and not terminated;
* seeding: :meth:`~HydroSpeedVecEnv.seed` (``seed + k`` for env ``k``, applied at the next
  :meth:`~HydroSpeedVecEnv.reset`), and env ``k`` keeps its own random stream across auto-resets,
  so its episodes are exactly those of a single ``HydroSpeed-v0`` env reset with ``seed + k``
  (``tests/test_sb3.py`` checks observations, rewards and dones step for step against
  ``DummyVecEnv``);
* :meth:`~stable_baselines3.common.vec_env.VecEnv.set_options` options are passed to each env's
  next reset, as ``DummyVecEnv`` does;
* rewards are float32 like ``DummyVecEnv``'s.

Episode statistics (``info["episode"]``, SB3's ``ep_rew_mean``) come from wrapping it in
:class:`~stable_baselines3.common.vec_env.VecMonitor`, the vectorised ``Monitor``::

    from stable_baselines3 import PPO
    from stable_baselines3.common.vec_env import VecMonitor, VecNormalize
    from hydro_gym.sb3 import HydroSpeedVecEnv

    env = VecNormalize(VecMonitor(HydroSpeedVecEnv(64, seed=0)))
    PPO("MlpPolicy", env, n_steps=256, batch_size=4096).learn(1_000_000)

Importing this module imports stable-baselines3; ``import hydro_gym`` does not.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any, cast

import gymnasium as gym
import numpy as np
import numpy.typing as npt
from gymnasium.utils import seeding
from stable_baselines3.common.vec_env.base_vec_env import VecEnv, VecEnvIndices, VecEnvObs, VecEnvStepReturn

from hydro_gym.envs.config import version_kwargs
from hydro_gym.envs.vector import HydroSpeedVectorEnv

__all__ = ["HydroSpeedVecEnv"]


class _RowStreams:
    """Stands in for the native env's ``np_random`` during one masked reset of ``m`` rows.

    The native env draws every row of a reset from one generator, as row ``j`` of one
    ``np_random.random((m, d))`` matrix (``tasks.draw_episodes``: "every episode consumes exactly
    ``_N_DRAWS`` numbers ... episode k of a batch sees the same numbers as a batch of one seeded
    alike"). Here row ``j`` of that matrix comes from row ``j``'s own generator, which is what a
    single env seeded alike draws. Any other use of the generator fails loudly (no other method;
    a shape that is not ``(m, d)`` raises), so a change of the native draws cannot silently break
    the equivalence with ``DummyVecEnv`` (which ``tests/test_sb3.py`` checks). One native reset
    for all finished rows costs about what one row costs; a reset per row was 0.5 ms each.
    """

    def __init__(self, rngs: Sequence[np.random.Generator]) -> None:
        self._rngs = rngs

    def random(self, size: tuple[int, int]) -> npt.NDArray[np.float64]:
        """Row ``j`` drawn from generator ``j``: ``rngs[j].random(d)``."""
        m, d = size
        if m != len(self._rngs):
            raise RuntimeError(
                f"the native env drew {m} rows for a reset of {len(self._rngs)}; hydro_gym.sb3 needs one row each"
            )
        return np.stack([rng.random(d) for rng in self._rngs])


class HydroSpeedVecEnv(VecEnv):
    """``num_envs`` HydroSpeed-v0 plants as one SB3 ``VecEnv``, stepped by the native vector env.

    The sub-envs are rows of one :class:`~hydro_gym.envs.vector.HydroSpeedVectorEnv` (held as
    :attr:`venv`), so they share its configuration: :meth:`get_attr` returns the native env's
    attribute for every index, :meth:`set_attr` sets it for all at once, and :meth:`env_method`
    calls the method once on the native env and returns its result for every index.
    :meth:`env_is_wrapped` is False (no Gymnasium wrappers around the rows; use
    ``VecMonitor`` for episode statistics). :meth:`render` shows env 0.

    Each env ``k`` draws its episodes from its own generator (``seed + k`` after
    :meth:`seed`), as a single env would; the native env itself draws every row from one shared
    stream; the adapter hands it the rows' own generators for each reset (see :class:`_RowStreams`).

    Args:
        num_envs: number of plants.
        seed: if given, :meth:`seed` is called with it (env ``k`` gets ``seed + k`` at the first
            reset) and the action space is seeded with it, like SB3's ``make_vec_env``.
        render_mode: ``None``, ``"rgb_array"`` or ``"human"``; renders env 0.
        full_info: put the single env's ``info`` entries (plant state, reference, voltage, load,
            time, plant parameters; SI units) into every step's ``infos[i]``, like
            ``DummyVecEnv``. Off by default: building ``num_envs`` dicts of 11 floats per step
            about doubles the cost of a step at 256 envs; ``infos[i]`` then holds only SB3's keys.
            :attr:`reset_infos` always holds the full reset info.
        **env_kwargs: the keywords of :class:`~hydro_gym.envs.hydro_speed.HydroSpeedEnv`
            (``max_episode_steps`` too, as for the native env).
    """

    def __init__(
        self,
        num_envs: int,
        seed: int | None = None,
        *,
        render_mode: str | None = None,
        full_info: bool = False,
        env_id: str = "HydroSpeed-v0",
        **env_kwargs: Any,
    ) -> None:
        # the id's registered keyword defaults (v1's reward weights), then the caller's keywords
        kwargs = {**version_kwargs(env_id), **env_kwargs}
        self.env_id = env_id
        self.venv = HydroSpeedVectorEnv(num_envs=num_envs, render_mode=render_mode, **kwargs)
        super().__init__(self.venv.num_envs, self.venv.single_observation_space, self.venv.single_action_space)
        # DummyVecEnv exposes its envs' metadata (render_fps for VecVideoRecorder)
        self.metadata = {**self.venv.metadata, "render_modes": self.metadata["render_modes"]}
        self.full_info = bool(full_info)
        self._rngs: list[np.random.Generator | None] = [None] * self.num_envs
        self._actions: npt.NDArray[Any] | None = None
        self._started = False
        if seed is not None:
            self.seed(seed)
            self.action_space.seed(seed)

    # ---- reset and step ----
    def _reset_rows(
        self, rows: Sequence[int], options: Sequence[dict[str, Any]] | None = None
    ) -> npt.NDArray[np.float32]:
        """Start new episodes in ``rows``, row ``k`` drawing from its own generator; returns all observations.

        Rows without options are reset by one masked native reset, rows with options (scripted
        evaluation) one by one. The per-row draws go through :class:`_RowStreams`.
        """
        plain = [k for j, k in enumerate(rows) if options is None or not options[j]]
        groups: list[tuple[list[int], dict[str, Any]]] = [(plain, {})] if plain else []
        if options is not None:
            groups += [([k], dict(options[j])) for j, k in enumerate(rows) if options[j]]
        venv = self.venv
        shared = venv.np_random
        obs: npt.NDArray[np.float32] | None = None
        for group, opts in groups:
            for k in group:
                if self._rngs[k] is None:  # never seeded: OS entropy, as a single env's first reset(seed=None)
                    self._rngs[k] = seeding.np_random(None)[0]
            mask = np.zeros(self.num_envs, dtype=np.bool_)
            mask[group] = True
            venv.np_random = cast(Any, _RowStreams([cast(np.random.Generator, self._rngs[k]) for k in group]))
            try:
                obs, info = venv.reset(options={**opts, "reset_mask": mask})
            finally:
                venv.np_random = shared
            columns = {key: v[group].tolist() for key, v in info.items() if not key.startswith("_")}
            for j, k in enumerate(group):
                self.reset_infos[k] = {key: col[j] for key, col in columns.items()}
        assert obs is not None
        return obs

    def reset(self) -> VecEnvObs:
        """Reset every env: seeds from :meth:`seed` and options from ``set_options`` apply once, then are cleared."""
        for k, s in enumerate(self._seeds):
            if s is not None:
                self._rngs[k] = seeding.np_random(int(s))[0]
        if not self._started:
            # the native env's first reset must cover every row; its draws come from a throwaway
            # generator and every row is drawn again below from its own
            self.venv.reset(seed=0)
            self._started = True
        obs = self._reset_rows(range(self.num_envs), self._options)
        self._reset_seeds()
        self._reset_options()
        return obs

    def step_async(self, actions: np.ndarray) -> None:
        """Store the actions ``(num_envs, 1)`` for :meth:`step_wait`."""
        self._actions = actions

    def step_wait(self) -> VecEnvStepReturn:
        """Step every env; finished envs are reset at once (their last observation goes into the infos)."""
        if not self._started:
            raise gym.error.ResetNeeded("call reset() before step()")
        if self._actions is None:
            raise RuntimeError("step_async() must come before step_wait()")
        obs, rewards, terminated, truncated, info = self.venv.step(self._actions)
        dones = terminated | truncated
        if self.full_info:
            keys = [k for k in info if not k.startswith("_")]
            rows = np.stack([info[k] for k in keys], axis=1).tolist()
            infos: list[dict[str, Any]] = [dict(zip(keys, row, strict=True)) for row in rows]
            for d in infos:
                d["TimeLimit.truncated"] = False
        else:
            infos = [{"TimeLimit.truncated": False} for _ in range(self.num_envs)]
        if dones.any():
            ended = np.flatnonzero(dones).tolist()
            for k in ended:
                infos[k]["terminal_observation"] = obs[k].copy()
                infos[k]["TimeLimit.truncated"] = bool(truncated[k] and not terminated[k])
            obs = self._reset_rows(ended)
        return obs, rewards.astype(np.float32), dones, infos

    def seed(self, seed: int | None = None) -> Sequence[int | None]:
        """SB3's convention: env ``k`` is reset with ``seed + k`` at the next :meth:`reset` (a random base if None)."""
        return super().seed(seed)

    # ---- attributes and methods of the shared native env ----
    def _count(self, indices: VecEnvIndices) -> int:
        return len(list(self._get_indices(indices)))

    def get_attr(self, attr_name: str, indices: VecEnvIndices = None) -> list[Any]:
        """The native env's attribute, once per index (the rows share it)."""
        value = getattr(self.venv, attr_name)
        return [value] * self._count(indices)

    def set_attr(self, attr_name: str, value: Any, indices: VecEnvIndices = None) -> None:
        """Set an attribute of the native env; the rows share it, so ``indices`` must cover every env."""
        if sorted(set(self._get_indices(indices))) != list(range(self.num_envs)):
            raise ValueError(
                f"the {self.num_envs} envs are rows of one native vector env and share {attr_name!r}: "
                "set_attr must target all of them (indices=None)"
            )
        setattr(self.venv, attr_name, value)

    def env_method(
        self, method_name: str, *method_args: Any, indices: VecEnvIndices = None, **method_kwargs: Any
    ) -> list[Any]:
        """Call a method of the native env once; its result is returned once per index."""
        result = getattr(self.venv, method_name)(*method_args, **method_kwargs)
        return [result] * self._count(indices)

    def env_is_wrapped(self, wrapper_class: type[gym.Wrapper], indices: VecEnvIndices = None) -> list[bool]:
        """False for every index: the rows are not Gymnasium envs, so nothing wraps them."""
        return [False] * self._count(indices)

    # ---- rendering ----
    def get_images(self) -> Sequence[np.ndarray | None]:
        """The frame of env 0, the only env the native vector env renders."""
        if self.render_mode != "rgb_array":
            return [None]
        return [self.venv.render()]

    def render(self, mode: str | None = None) -> np.ndarray | None:
        """Render env 0 (``rgb_array``: return its frame; ``human``: update its window)."""
        if self.render_mode == "human" and mode in (None, "human"):
            self.venv.render()
            return None
        return super().render(mode=mode)

    def close(self) -> None:
        """Close the native env (and its render window, if any)."""
        self.venv.close()
