"""Residual RL: the agent learns a correction on top of a PID baseline.

``action = clip(a_pid(obs) + scale * a_policy(obs), -1, 1)``. The policy starts near zero, so the
agent starts at the PID's performance and only has to learn what the PID gets wrong (the hydraulic
resonance, the plant spread).

The same composition (:func:`_compose`) is used for training (:class:`ResidualActionWrapper`, an env
wrapper) and for evaluation (:class:`ResidualController`), so they cannot drift apart.

Bases (by name, so a saved agent can rebuild its base) are the baselines of :mod:`baselines.registry` marked
``residual_base`` (:func:`base_names`). A cascade PID (``tuned_pid``, ``tuned_pid_robust``, ``tuned_pid_fc``,
``default_pid``) is rebuilt with the gains and friction compensation the agent recorded at training; the adaptive
LQI ``lqi_adaptive`` (the LQI scheduled on the plant it identifies online) is built by the registry for the task
it runs on (``task``, the env keywords the agent trained with, recorded in its spec), so its identifier starts
at the centre of that task's box.

One base is no controller: ``hold`` (:data:`HOLD`) is the previous action, read from the observation, so that
``clip(a_prev + scale a_policy, -1, 1)`` makes the policy's action the voltage's change per step (an incremental
action, as a PI law acts on the rate). A one-step action then moves the voltage for good: SAC's critic, flat in the
voltage where the swashplate sticks (a one-step pulse cannot break stiction, so Q(s, a) ~ V(s)), sees what a push
is worth (``agents/README.md``, SAC).

Training on the native batched VecEnv uses :class:`VecResidualAction`, the same composition over a
batch (one batched PID for all plants, reset per finished episode).
"""

from __future__ import annotations

from typing import Any

import gymnasium
import numpy as np

from baselines import registry as baselines
from hydro_gym.controllers import BatchController, PlantEstimate, reset_controller
from hydro_gym.envs.spec import Obs

__all__ = [
    "HOLD",
    "HoldPrevious",
    "POLICY_SPACE",
    "wrapper_kwargs",
    "base_names",
    "base_gains",
    "base_friction_compensation",
    "make_base",
    "ResidualActionWrapper",
    "ResidualController",
    "VecResidualAction",
]


#: The policy's action space: one correction in [-1, 1] (``scale`` times it is added to the base's action).
POLICY_SPACE = gymnasium.spaces.Box(-1.0, 1.0, (1,), dtype=np.float32)


#: The base that is no controller: the previous action (:class:`HoldPrevious`), for an incremental action.
HOLD = "hold"


class HoldPrevious(BatchController):
    """The previous action the observation carries (``Obs.PREV_ACTION``): the base of an incremental action.

    Memoryless (the env keeps the previous action, 0 at an episode start), model-free, the same for every task.
    """

    def act(self, obs: np.ndarray, deterministic: bool = True) -> np.ndarray:
        """The previous normalised action of each observation row."""
        return np.asarray(obs, dtype=np.float32)[:, Obs.PREV_ACTION]


def base_names() -> list[str]:
    """Every residual base, sorted: the baselines of :data:`baselines.registry.BASELINES` marked ``residual_base``
    (the cascade PIDs and the adaptive LQI), and :data:`HOLD`."""
    return sorted([HOLD, *(n for n, b in baselines.BASELINES.items() if b.residual_base)])


def _check(name: str) -> baselines.Baseline | None:
    """The registry's baseline ``name`` (None for :data:`HOLD`); a ``ValueError`` for an unknown base."""
    if name not in base_names():
        raise ValueError(f"unknown residual base {name!r}; choose one of {base_names()}")
    return None if name == HOLD else baselines.BASELINES[name]


def base_friction_compensation(name: str) -> float:
    """The friction-compensation fraction base ``name`` was tuned with (0 for the bases without)."""
    b = _check(name)
    return 0.0 if b is None else b.friction_compensation()


def base_gains(name: str) -> dict[str, float] | None:
    """The current gains of base ``name``, a cascade PID (None for another base, which has none to record)."""
    b = _check(name)
    return None if b is None else b.gains()


def _task_config(name: str, task: dict[str, Any] | None, cfg: Any = None) -> Any:
    """The task a base is built for: ``cfg`` (the env it acts on) if given, else ``task``'s keywords."""
    if cfg is not None:
        return cfg
    from hydro_gym.envs.config import TaskConfig

    try:
        return TaskConfig.from_kwargs(dict(task or {}))
    except (TypeError, ValueError) as exc:
        raise ValueError(f"residual base {name!r}: task {task!r}: {exc}") from None


def _env_config(env: Any) -> Any:
    """The ``TaskConfig`` of the env a wrapper wraps (a gym env or an SB3 VecEnv), or None if it has none."""
    try:
        if hasattr(env, "get_attr"):  # an SB3 VecEnv: the sub-envs share one task
            return env.get_attr("config", [0])[0]
        return getattr(env.unwrapped, "config", None)
    except (AttributeError, IndexError, TypeError):
        return None


def make_base(
    name: str,
    gains: dict[str, float] | None = None,
    friction_compensation: float | None = None,
    task: dict[str, Any] | None = None,
    cfg: Any = None,
    speed_deadband: float | None = None,
    reference_jump_rate: float | None = None,
) -> Any:
    """A fresh base built for a task: ``cfg`` (a ``TaskConfig``, the env the base acts on) or, without one,
    ``task`` (``TaskConfig`` keywords; None: the defaults). A PID base is a ``CascadePID`` at the task's period
    and voltage limit with the recorded gains, friction compensation and speed dead band (or base ``name``'s
    current ones); a model-based base is built from the task (its identifier starts at the centre of the task's
    box). ``reference_jump_rate`` [rad/s^2] sets the prefilter of a base that has one (the cascades, the LQI:
    :class:`baselines.pid.SetValuePrefilter`; None: its default, 0: the plain lag of the bases before 0.9.0)."""
    b = _check(name)
    if b is None:
        return HoldPrevious()
    c = _task_config(name, task, cfg)
    if not b.is_cascade:
        base = b.make(c, 0)
    else:
        fc = b.friction_compensation() if friction_compensation is None else float(friction_compensation)
        db = b.speed_deadband() if speed_deadband is None else float(speed_deadband)
        base = baselines.cascade(c, gains if gains is not None else b.gains(), fc, db)
    if reference_jump_rate is not None and hasattr(base, "prefilter"):
        base.prefilter.jump = float(reference_jump_rate) * base.dt
    return base


def wrapper_kwargs(residual: dict[str, Any]) -> dict[str, Any]:
    """The keyword arguments of :class:`ResidualActionWrapper` / :class:`VecResidualAction` from a run's
    ``residual`` record (``run.json``: base, scale, and where recorded gains, friction compensation, task).

    Raises:
        ValueError: a record of a composition this version no longer has (the blend, gate and fade modes and
            the observed base features were experiments: ``docs/HISTORY.md``, reproducible at ``notebook-0.3``).
    """
    mode = residual.get("mode", "add")
    if mode != "add" or residual.get("observe", False):
        raise ValueError(
            f"residual mode {mode!r} (observe={residual.get('observe', False)!r}) is not supported: only the "
            "additive residual ships (the experiments are reproducible at the tag notebook-0.3)"
        )
    return {
        "base": residual["base"],
        "scale": residual["scale"],
        "gains": residual.get("gains"),
        "friction_compensation": residual.get("friction_compensation"),
        # recorded gains without a recorded dead band were tuned without one (the files before 0.9.0)
        "speed_deadband": residual.get("speed_deadband", None if residual.get("gains") is None else 0.0),
        # a run recorded before 0.9.0 trained on a base whose prefilter lagged every change of the set value
        "reference_jump_rate": residual.get("reference_jump_rate", 0.0),
        "task": residual.get("task"),
    }


class ResidualActionWrapper(gymnasium.Wrapper):
    """Env wrapper: the agent's action is added (times ``scale``) to the base controller's action.

    The observation is unchanged (the agent sees what the base sees); the base is built for the wrapped env's
    task and reset at every episode start.
    """

    _a_base: Any = None

    def __init__(
        self,
        env: gymnasium.Env,
        base: str = "tuned_pid",
        scale: float = 0.3,
        gains: dict[str, float] | None = None,
        friction_compensation: float | None = None,
        task: dict[str, Any] | None = None,
        speed_deadband: float | None = None,
        reference_jump_rate: float | None = None,
    ) -> None:
        super().__init__(env)
        self.base_name = base
        self.scale = float(scale)
        self.action_space = POLICY_SPACE
        self.base = make_base(
            base,
            gains,
            friction_compensation,
            task,
            cfg=_env_config(env),
            speed_deadband=speed_deadband,
            reference_jump_rate=reference_jump_rate,
        )
        self._obs: np.ndarray | None = None

    def _arrive(self, obs: Any) -> Any:
        """A new observation: the base acts on it now (its action is kept for :meth:`step`)."""
        self._obs = obs
        self._a_base, _ = self.base.predict(obs, deterministic=True)
        return obs

    def reset(self, **kwargs: Any) -> tuple[Any, dict[str, Any]]:
        self.base.reset()
        obs, info = self.env.reset(**kwargs)
        return self._arrive(obs), info

    def step(self, action: Any) -> tuple[Any, float, bool, bool, dict[str, Any]]:
        total = _compose(_take_base_action(self), action, self.scale, 1)
        obs, reward, terminated, truncated, info = self.env.step(total.reshape(-1))
        return self._arrive(obs), float(reward), terminated, truncated, info


class ResidualController(BatchController):
    """Controller protocol: a base controller plus ``scale`` times a learned policy (batched like both).

    ``act`` is ``clip(a_base + scale a_policy, -1, 1)``. A new episode forgets the rows of both the base and the
    policy; the base's plant estimate (if it publishes one) is the controller's.
    """

    def __init__(self, base: Any, policy: Any, scale: float, name: str = "residual") -> None:
        self.base = base
        self.policy = policy
        self.scale = float(scale)
        self.name = name

    def _forget(self, mask: Any) -> None:
        """Forget the base controller's memory, and the policy's if it has one (precision features)."""
        reset_controller(self.base, mask)
        reset_controller(self.policy, mask)

    def estimate(self) -> PlantEstimate | None:
        """The base's plant estimate (None if it publishes none)."""
        return self.base.estimate() if isinstance(self.base, BatchController) else None

    def act(self, obs: np.ndarray, deterministic: bool = True) -> np.ndarray:
        """The composed actions ``(n, 1)`` for the observation rows ``obs``."""
        a_base, _ = self.base.predict(obs, deterministic=True)
        a_pol, _ = self.policy.predict(obs, deterministic=deterministic)
        return _compose(a_base, a_pol, self.scale, obs.shape[0])


def _take_base_action(wrapper: Any) -> Any:
    """A wrapper's base action for its last observation (taken on arrival; a wrapper pickled before the base
    acted on arrival has none, and its base acts now)."""
    a = wrapper._a_base
    if a is None:
        a, _ = wrapper.base.predict(wrapper._obs, deterministic=True)
    wrapper._a_base = None
    return a


def _compose(base_action: Any, action: Any, scale: float, n: int) -> np.ndarray:
    """The applied action ``(n, 1)``, ``clip(a_base + scale a, -1, 1)`` in float32: the one arithmetic of both
    wrappers and the controller."""
    b = np.reshape(np.asarray(base_action, dtype=np.float32), (n, 1))
    a = np.reshape(np.asarray(action, dtype=np.float32), (n, 1))
    return np.clip(b + scale * a, -1.0, 1.0).astype(np.float32)


try:
    from stable_baselines3.common.vec_env import VecEnvWrapper as _VecEnvWrapper
except ImportError:  # pragma: no cover - SB3 is a dependency of agents/
    _VecEnvWrapper = object  # type: ignore[assignment,misc]


class VecResidualAction(_VecEnvWrapper):  # type: ignore[misc,valid-type]
    """:class:`ResidualActionWrapper` over a batched VecEnv: one batched base for every plant.

    ``step_async(a)`` sends ``clip(a_base(obs) + scale a, -1, 1)``, with ``obs`` the raw observation the
    wrapped VecEnv returned last (wrap it *inside* ``VecNormalize``); a finished episode resets its
    row of the base's memory, as the single-env wrapper resets its base at every ``reset``. The base's
    memory is an attribute, so a checkpoint (``agents.checkpoint``) pickles it with the wrapper.
    """

    _a_base: Any = None

    def __init__(
        self,
        venv: Any,
        base: str = "tuned_pid",
        scale: float = 0.3,
        gains: dict[str, float] | None = None,
        friction_compensation: float | None = None,
        task: dict[str, Any] | None = None,
        speed_deadband: float | None = None,
        reference_jump_rate: float | None = None,
    ) -> None:
        super().__init__(venv, action_space=POLICY_SPACE)
        self.base_name = base
        self.scale = float(scale)
        self.base = make_base(
            base,
            gains,
            friction_compensation,
            task,
            cfg=_env_config(venv),
            speed_deadband=speed_deadband,
            reference_jump_rate=reference_jump_rate,
        )
        self._obs: Any = None

    def _arrive(self, obs: Any) -> Any:
        """New observations: the base acts on them now (its actions are kept for :meth:`step_async`)."""
        self._obs = obs
        self._a_base, _ = self.base.predict(obs, deterministic=True)
        return obs

    def reset(self) -> Any:
        self.base.reset()
        return self._arrive(self.venv.reset())

    def step_async(self, actions: np.ndarray) -> None:
        if self._obs is None:
            raise RuntimeError("VecResidualAction: call reset() before step()")
        self.venv.step_async(_compose(_take_base_action(self), actions, self.scale, self.num_envs))

    def step_wait(self) -> Any:
        obs, rewards, dones, infos = self.venv.step_wait()
        done = np.asarray(dones, dtype=bool)
        if done.any():
            self.base.reset(done)
        return self._arrive(obs), rewards, dones, infos
