"""HydroSpeedVectorEnv: N HydroSpeed-v0 plants stepped by one batched kernel call."""

from __future__ import annotations

from typing import Any

import gymnasium as gym
import numpy as np
import numpy.typing as npt
from gymnasium import spaces
from gymnasium.vector import AutoresetMode, VectorEnv
from gymnasium.vector.utils import batch_space

from hydro_gym.envs.config import TaskConfig
from hydro_gym.envs.core import INFO_KEYS, TaskBatch
from hydro_gym.envs.render import EpisodeRenderer
from hydro_gym.envs.spec import OBS_BOUND, OBS_SIZE

__all__ = ["HydroSpeedVectorEnv"]


class HydroSpeedVectorEnv(VectorEnv[npt.NDArray[np.float32], npt.NDArray[np.float32], npt.NDArray[Any]]):
    """``num_envs`` HydroSpeed-v0 episodes advanced together: one kernel call per step for all.

    Returned by ``gymnasium.make_vec("HydroSpeed-v0", num_envs=N)`` (the vector entry point).
    Each sub-env draws its own plant, reference, load and start at every reset, from this
    env's ``np_random`` (sub-env 0 after ``reset(seed=s)`` sees exactly the episode that
    ``HydroSpeedEnv`` sees after ``reset(seed=s)``). Observation, reward, info and episode end
    are those of :class:`~hydro_gym.envs.hydro_speed.HydroSpeedEnv`, computed by the same
    batched code in :mod:`hydro_gym.envs.core`.

    * **Autoreset**: next-step (``metadata["autoreset_mode"] = AutoresetMode.NEXT_STEP``): the
      step after a sub-env terminates or truncates resets it, ignores its action, and returns
      its first observation with reward 0 and both flags False. Autoresets draw with no options.
    * **Truncation**: on each sub-env's own clock at ``episode_seconds``, or earlier at
      ``max_episode_steps`` if given (the id registers none, so ``make_vec`` gives
      ``ceil(episode_seconds / dt)`` steps, as the single env does).
    * **reset(seed=int, options=...)**: the single env's options apply to every sub-env being
      reset; ``options["reset_mask"]`` (bool, shape ``(num_envs,)``) resets only some. Callable
      profiles are evaluated per sub-env in Python (scripted evaluation, not training speed).
    * **info**: every key of the single env as an array over sub-envs, with Gymnasium's
      ``"_key"`` masks (all True).

    Args:
        num_envs: number of sub-envs.
        max_episode_steps: optional cap on the episode length in steps.
        render_mode: ``None``, ``"rgb_array"`` or ``"human"``: renders sub-env 0 only, the picture of
            the single env (:meth:`render` returns one frame, not one per sub-env);
            ``metadata["render_fps"]`` is ``1 / dt``.
        **kwargs: the keywords of :class:`~hydro_gym.envs.hydro_speed.HydroSpeedEnv`; unknown
            keywords raise ``ValueError``.
    """

    # render_fps: one frame per control period, set per instance to 1 / dt (see HydroSpeedEnv)
    metadata = {"render_modes": ["human", "rgb_array"], "render_fps": 200.0, "autoreset_mode": AutoresetMode.NEXT_STEP}

    def __init__(
        self, num_envs: int = 1, max_episode_steps: int | None = None, render_mode: str | None = None, **kwargs: Any
    ) -> None:
        if isinstance(num_envs, bool) or not isinstance(num_envs, (int, np.integer)) or num_envs < 1:
            raise ValueError(f"num_envs must be a positive integer, got {num_envs!r}")
        if max_episode_steps is not None and (
            isinstance(max_episode_steps, bool)
            or not isinstance(max_episode_steps, (int, np.integer))
            or max_episode_steps < 1
        ):
            raise ValueError(f"max_episode_steps must be a positive integer or None, got {max_episode_steps!r}")
        if render_mode is not None and render_mode not in self.metadata["render_modes"]:
            raise ValueError(f"render_mode must be None or one of {self.metadata['render_modes']}, got {render_mode!r}")
        self.config = TaskConfig.from_kwargs(kwargs)
        self.num_envs = int(num_envs)
        self.render_mode = render_mode
        self.metadata = {**self.metadata, "render_fps": 1.0 / self.config.dt}
        self._renderer = (
            None
            if render_mode is None
            else EpisodeRenderer(render_mode, self.config.episode_seconds, self.config.max_voltage)
        )
        self.single_action_space = spaces.Box(-1.0, 1.0, (1,), dtype=np.float32)
        self.action_space = batch_space(self.single_action_space, self.num_envs)
        self.single_observation_space = spaces.Box(-OBS_BOUND, OBS_BOUND, (OBS_SIZE,), dtype=np.float32)
        self.observation_space = batch_space(self.single_observation_space, self.num_envs)
        self._task = TaskBatch(
            self.config, self.num_envs, None if max_episode_steps is None else int(max_episode_steps)
        )
        self.max_episode_steps = self._task.max_steps
        self._autoreset = np.zeros(self.num_envs, dtype=np.bool_)
        self._all = np.ones(self.num_envs, dtype=np.bool_)
        self._needs_reset = True

    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[npt.NDArray[np.float32], dict[str, Any]]:
        """Reset all sub-envs (or those in ``options["reset_mask"]``); returns observations and info."""
        if seed is not None and (isinstance(seed, bool) or not isinstance(seed, (int, np.integer))):
            raise ValueError(f"HydroSpeedVectorEnv takes one integer seed for all sub-envs, got {seed!r}")
        super().reset(seed=None if seed is None else int(seed))
        opts = dict(options or {})
        idx = None
        if "reset_mask" in opts:
            mask = np.asarray(opts.pop("reset_mask"))
            if mask.dtype != np.bool_ or mask.shape != (self.num_envs,):
                raise ValueError(f"options['reset_mask'] must be a bool array of shape ({self.num_envs},)")
            if self._needs_reset and not mask.all():
                raise ValueError("the first reset must reset every sub-env")
            idx = np.flatnonzero(mask)
        else:
            idx = np.arange(self.num_envs)
        self._task.reset(self.np_random, opts, idx)
        self._autoreset[idx] = False
        self._needs_reset = False
        if self._renderer is not None and idx.shape[0] and idx[0] == 0:
            self._renderer.reset(self._task.info_row(0))
        return self._task.obs.copy(), self._info()

    def step(
        self, actions: npt.ArrayLike
    ) -> tuple[
        npt.NDArray[np.float32], npt.NDArray[np.float64], npt.NDArray[np.bool_], npt.NDArray[np.bool_], dict[str, Any]
    ]:
        """Advance every sub-env one control period; sub-envs that ended last step are reset instead."""
        if self._needs_reset:
            raise RuntimeError("call reset() before step()")
        task = self._task
        a = task.check_actions(actions)
        rewards, terminated, truncated = task.step(a)
        restarted = False
        if self._autoreset.any():
            idx = np.flatnonzero(self._autoreset)
            task.reset(self.np_random, None, idx)
            rewards[idx] = 0.0
            terminated[idx] = False
            truncated[idx] = False
            restarted = bool(self._autoreset[0])
        self._autoreset = terminated | truncated
        if self._renderer is not None:
            if restarted:
                self._renderer.reset(task.info_row(0))
            else:
                self._renderer.step(task.info_row(0), bool(self._autoreset[0]))
        return task.obs.copy(), rewards, terminated, truncated, self._info()

    def _info(self) -> dict[str, Any]:
        info: dict[str, Any] = self._task.info_arrays()
        for k in INFO_KEYS:
            info["_" + k] = self._all
        return info

    # one frame, not Gymnasium's tuple of one frame per sub-env (hence the override of the return type)
    def render(self) -> npt.NDArray[np.uint8] | None:  # type: ignore[override]
        """Plot sub-env 0's episode so far (``rgb_array``: return its 480x640 RGB image; ``human``: update the window).

        One frame, not Gymnasium's tuple of one frame per sub-env: a batch of thousands of plants
        is watched through one of them.
        """
        if self._renderer is None:
            gym.logger.warn('render() without a render_mode; make the env with render_mode="rgb_array" or "human"')
            return None
        return self._renderer.render()

    def close_extras(self, **kwargs: Any) -> None:
        """Close the render window, if any (called by ``close``)."""
        if self._renderer is not None:
            self._renderer.close()
