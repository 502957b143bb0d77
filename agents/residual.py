"""Residual RL: the agent learns a correction on top of a PID baseline.

``action = clip(a_pid(obs) + scale * a_policy(obs), -1, 1)``. The policy starts near zero, so the
agent starts at the PID's performance and only has to learn what the PID gets wrong (the hydraulic
resonance, the plant spread).

``mode="blend"`` instead gives the policy two actions ``(u, g)`` and applies
``clip((1 - w) a_base + w u, -1, 1)`` with ``w = (clip(g, -1, 1) + 1) / 2``: a learned hand-over between
the base and the policy's own action (``w = 1`` is the pure policy, ``w = 0`` the base; ``scale`` is unused).

``mode="gate"`` hands over on the speed error instead of a learned weight: with one action ``u`` and
``w = clip(|e| / band, 0, 1)`` (``e`` the observation's speed error in rad/s), it applies
``clip((1 - w) (a_base + scale u) + w u, -1, 1)``: the pure policy far from the set value (the rise at
full voltage and the braking, which a residual of bounded scale cannot learn on a base that rises
gently), the residual within ``band`` of it (the base's integral action, the small correction). The
schedule is a function of the observation, so the policy knows its authority.

``mode="fade"`` is ``add`` with the residual's authority faded out near the set value:
``clip(a_base + scale w u, -1, 1)`` with the same ``w = clip(|e| / band, 0, 1)``: the policy shapes the rise
and the braking, and within ``band`` of the set value the base lands the plate on its own. (Tried in
agents/PILOT5.md: the base alone lands ``lqi_adaptive_fast``'s own approach exactly, but not the policy's, and
the late error grew 3-6x.)
Where the base rises gently and the policy can rise at full voltage, a residual of bounded scale cannot
undo the base; the blend can, and can leave the settled loop to the base (agents/PILOT3.md). A base that
can track (the LQIs: ``baselines.lqi.LQI.track``) is told the applied action and the policy's weight after
every step, so its integrators follow the policy while it is in charge (bumpless transfer).

``observe=True`` (``--residual-observe``) appends what the base is doing to the policy's observation, as in
residual policy learning (Silver et al. 2018, ``pi(s) = pi_0(s) + f(s, pi_0(s))``): the base's action this
step and, for a base that identifies its plant (``lqi_adaptive``), its estimates of pump speed, bulk modulus
and load torque (:func:`base_features`). Without it the policy sees only the applied voltage of the last
step and cannot tell the base's part from its own.

The same composition (:func:`_compose`) is used for training (:class:`ResidualActionWrapper`, an env
wrapper) and for evaluation (:class:`ResidualController`), so they cannot drift apart.

Bases (by name, so a saved agent can rebuild its base): ``tuned_pid`` (``CascadePID`` with
``baselines/tuned_gains.json``), ``tuned_pid_robust`` (``baselines/tuned_gains_robust.json``),
``tuned_pid_fc`` (``baselines/tuned_gains_fc.json``, with its friction compensation) and
``default_pid`` (``CascadePID`` with its default gains); and the model-based ``lqi_adaptive``
(:class:`baselines.lqi.AdaptiveLQI`: the LQI scheduled on the plant it identifies online), which has
no gains file: it is built from the task it runs on (``task``, the env keywords the agent trained with,
recorded in ``run.json``'s ``residual``), so its identifier starts at the centre of that task's box.

Training on the native batched VecEnv uses :class:`VecResidualAction`, the same composition over a
batch (one batched PID for all plants, reset per finished episode).
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import gymnasium
import numpy as np

from hydro_gym.controllers import BatchController, PlantEstimate, reset_controller
from hydro_gym.envs.spec import SPEED_SCALE, Obs

__all__ = [
    "BASES",
    "MODEL_BASES",
    "MODES",
    "DEFAULT_BAND",
    "action_size",
    "base_features",
    "n_base_features",
    "wrapper_kwargs",
    "base_names",
    "base_gains",
    "base_friction_compensation",
    "make_base",
    "ResidualActionWrapper",
    "ResidualController",
    "VecResidualAction",
]


def _tuned() -> dict[str, float]:
    from baselines import tune

    return tune.load_tuned_gains().to_dict()


def _tuned_robust() -> dict[str, float]:
    from baselines import tune

    return tune.load_tuned_gains(tune.GAINS_PATH.with_name("tuned_gains_robust.json")).to_dict()


def _tuned_fc() -> dict[str, float]:
    from baselines import tune

    return tune.load_tuned_gains(tune.GAINS_PATH.with_name("tuned_gains_fc.json")).to_dict()


def _default() -> dict[str, float]:
    from baselines import pid

    return pid.CascadeGains().to_dict()


#: Where each base's gains come from when an agent is trained; the gains are then recorded in the
#: agent's ``run.json``, so a later re-tune of ``tuned_gains.json`` does not change a trained agent.
BASES: dict[str, Callable[[], dict[str, float]]] = {
    "tuned_pid": _tuned,
    "tuned_pid_robust": _tuned_robust,
    "tuned_pid_fc": _tuned_fc,
    "default_pid": _default,
}

#: How the policy's action combines with the base's: ``add`` (``a_base + scale a``), ``blend``, ``gate`` or
#: ``fade`` (see the module).
MODES = ("add", "blend", "gate", "fade")

#: The default band [rad/s] of the gate and fade modes (see the module).
DEFAULT_BAND = 10.0


def action_size(mode: str = "add") -> int:
    """The policy's action size in residual ``mode``: 2 (``u``, ``g``) for ``blend``, else 1."""
    if mode not in MODES:
        raise ValueError(f"unknown residual mode {mode!r}; choose one of {list(MODES)}")
    return 2 if mode == "blend" else 1


def _policy_space(mode: str) -> gymnasium.spaces.Box:
    return gymnasium.spaces.Box(-1.0, 1.0, (action_size(mode),), dtype=np.float32)


def n_base_features(residual: dict[str, Any] | None) -> int:
    """How many numbers a run's ``residual`` record appends to the observation (0 unless ``observe``)."""
    if not residual or not residual.get("observe"):
        return 0
    return 1 + (3 if residual["base"] in MODEL_BASES else 0)


def base_features(base: Any, base_action: Any) -> np.ndarray:
    """What the base is doing, ``(n, k)`` float32 in [-1, 1]: its action, and for a base with an identifier
    (``base.ident``) its estimates of pump speed, bulk modulus and load, centred on the identifier's start
    and scaled by its prior's standard deviation (two half-widths of the task's box)."""
    a = np.asarray(base_action, dtype=np.float32).reshape(-1, 1)
    cols = [np.clip(a, -1.0, 1.0)]
    ident = getattr(base, "ident", None)
    if ident is not None:
        sd = np.sqrt(np.diagonal(ident.cov0))
        z = (ident.theta - ident.theta0) / np.where(sd > 0, sd, 1.0)
        cols.append(np.clip(z, -1.0, 1.0).astype(np.float32).reshape(a.shape[0], -1))
    return np.concatenate(cols, axis=1).astype(np.float32)


def _observed_space(space: Any, base: str) -> gymnasium.spaces.Box:
    """``space`` with base ``base``'s features (:func:`base_features`, in [-1, 1]) appended."""
    k = n_base_features({"base": base, "observe": True})
    low = np.concatenate([space.low, -np.ones(k, dtype=space.dtype)])
    high = np.concatenate([space.high, np.ones(k, dtype=space.dtype)])
    return gymnasium.spaces.Box(low, high, dtype=space.dtype)


def _lqi_adaptive(cfg: Any) -> Any:
    from baselines import lqi

    return lqi.lqi_adaptive(cfg)  # the report's ``lqi_adaptive`` row, as the registry builds it


#: Bases built from the task configuration (no gains): name -> the ``baselines`` factory ``(cfg) -> controller``.
MODEL_BASES: dict[str, Callable[[Any], Any]] = {"lqi_adaptive": _lqi_adaptive}


def base_names() -> list[str]:
    """Every residual base, sorted: the PIDs of :data:`BASES` and the model-based :data:`MODEL_BASES`."""
    return sorted([*BASES, *MODEL_BASES])


def _check(name: str) -> None:
    if name not in BASES and name not in MODEL_BASES:
        raise ValueError(f"unknown residual base {name!r}; choose one of {base_names()}")


#: Bases tuned with friction compensation, and the gains file that records its fraction.
_FC_FILES = {"tuned_pid_fc": "tuned_gains_fc.json"}


def base_friction_compensation(name: str) -> float:
    """The friction-compensation fraction base ``name`` was tuned with (0 for the bases without)."""
    _check(name)
    if name not in _FC_FILES:
        return 0.0
    import json

    from baselines import tune

    record = json.loads(tune.GAINS_PATH.with_name(_FC_FILES[name]).read_text())
    return float(record.get("friction_compensation", 0.0))


def base_gains(name: str) -> dict[str, float] | None:
    """The current gains of base ``name`` (None for a model-based base, which has none)."""
    _check(name)
    return None if name in MODEL_BASES else BASES[name]()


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
) -> Any:
    """A fresh base built for a task: ``cfg`` (a ``TaskConfig``, the env the base acts on) or, without one,
    ``task`` (``TaskConfig`` keywords; None: the defaults). A PID base is a ``CascadePID`` at the task's period
    and voltage limit with the recorded gains and friction compensation (or base ``name``'s current ones); a
    model-based base is built from the task (its identifier starts at the centre of the task's box)."""
    from baselines import pid

    _check(name)
    c = _task_config(name, task, cfg)
    if name in MODEL_BASES:
        return MODEL_BASES[name](c)
    fc = base_friction_compensation(name) if friction_compensation is None else float(friction_compensation)
    return pid.CascadePID(
        pid.CascadeGains.from_dict(gains if gains is not None else BASES[name]()),
        dt=c.dt,
        max_voltage=c.max_voltage,
        friction_compensation=fc,
    )


def wrapper_kwargs(residual: dict[str, Any]) -> dict[str, Any]:
    """The keyword arguments of :class:`ResidualActionWrapper` / :class:`VecResidualAction` from a run's
    ``residual`` record (``run.json``: base, scale, and where recorded gains, friction compensation, task, mode)."""
    return {
        "base": residual["base"],
        "scale": residual["scale"],
        "gains": residual.get("gains"),
        "friction_compensation": residual.get("friction_compensation"),
        "task": residual.get("task"),
        "mode": residual.get("mode", "add"),
        "band": residual.get("band", DEFAULT_BAND),
        "observe": residual.get("observe", False),
    }


class ResidualActionWrapper(gymnasium.Wrapper):
    """Env wrapper: the agent's action is added (times ``scale``) to the base controller's action.

    The observation is unchanged (the agent sees what the PID sees); the base controller is reset
    at every episode start.
    """

    #: how the policy's action combines with the base's (a class default: a wrapper pickled in a checkpoint
    #: before the blend existed has no ``mode`` of its own, and resumes as ``add``)
    mode: str = "add"
    band: float = DEFAULT_BAND
    observe: bool = False
    _a_base: Any = None

    def __init__(
        self,
        env: gymnasium.Env,
        base: str = "tuned_pid",
        scale: float = 0.3,
        gains: dict[str, float] | None = None,
        friction_compensation: float | None = None,
        task: dict[str, Any] | None = None,
        mode: str = "add",
        band: float = DEFAULT_BAND,
        observe: bool = False,
    ) -> None:
        super().__init__(env)
        self.base_name = base
        self.scale = float(scale)
        self.mode = mode
        self.band = _check_band(band)
        self.observe = _check_observe(observe)
        self.action_space = _policy_space(mode)
        self.base = make_base(base, gains, friction_compensation, task, cfg=_env_config(env))
        if self.observe:
            self.observation_space = _observed_space(env.observation_space, base)
        self._obs: np.ndarray | None = None

    def _arrive(self, obs: Any) -> Any:
        """A new observation: the base acts on it now (its action is kept for :meth:`step`)."""
        self._obs = obs
        self._a_base, _ = self.base.predict(obs, deterministic=True)
        return _with_base_features(self.base, obs, self._a_base) if self.observe else obs

    def reset(self, **kwargs: Any) -> tuple[Any, dict[str, Any]]:
        self.base.reset()
        obs, info = self.env.reset(**kwargs)
        return self._arrive(obs), info

    def step(self, action: Any) -> tuple[Any, float, bool, bool, dict[str, Any]]:
        total = _act(self, _take_base_action(self), action, 1)
        obs, reward, terminated, truncated, info = self.env.step(total.reshape(-1))
        return self._arrive(obs), float(reward), terminated, truncated, info


class ResidualController(BatchController):
    """Controller protocol: a base controller plus ``scale`` times a learned policy (batched like both).

    ``act`` is ``clip(a_base + scale a_policy, -1, 1)`` (or the blend or the gate, ``mode``); with ``observe`` the
    policy sees the observation with :func:`base_features` appended. A new episode forgets the rows of both the
    base and the policy; the base's plant estimate (if it publishes one) is the controller's.
    """

    def __init__(
        self,
        base: Any,
        policy: Any,
        scale: float,
        name: str = "residual",
        mode: str = "add",
        band: float = DEFAULT_BAND,
        observe: bool = False,
    ) -> None:
        self.base = base
        self.policy = policy
        self.scale = float(scale)
        self.name = name
        action_size(mode)
        self.mode = mode
        self.band = _check_band(band)
        self.observe = _check_observe(observe)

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
        a_base = np.asarray(a_base, dtype=np.float32)
        n = obs.shape[0]
        seen = _with_base_features(self.base, obs, a_base) if self.observe else obs
        a_pol, _ = self.policy.predict(seen, deterministic=deterministic)
        return _act(self, a_base, a_pol, n, obs)


def _with_base_features(base: Any, obs: Any, base_action: Any) -> np.ndarray:
    """The observation(s) ``obs`` (one row or a batch) with :func:`base_features` appended to each row."""
    o = np.asarray(obs, dtype=np.float32)
    f = base_features(base, base_action)
    return np.concatenate([o.reshape(f.shape[0], -1), f], axis=1).reshape(*o.shape[:-1], -1)


def _take_base_action(wrapper: Any) -> Any:
    """A wrapper's base action for its last observation (taken on arrival; a wrapper pickled before the base
    acted on arrival has none, and its base acts now)."""
    a = wrapper._a_base
    if a is None:
        a, _ = wrapper.base.predict(wrapper._obs, deterministic=True)
    wrapper._a_base = None
    return a


def _act(holder: Any, base_action: Any, action: Any, n: int, obs: Any = None) -> np.ndarray:
    """The applied action ``(n, 1)`` of ``holder`` (a wrapper or the controller: its ``base``, ``scale``, ``mode``,
    ``band``) for its base's and its policy's actions on ``obs`` (default: the wrapper's last, ``holder._obs``);
    a base that can track is told it (:func:`_track`)."""
    e = _error(holder._obs if obs is None else obs, n)
    b = np.reshape(base_action, (n, 1))
    total = _compose(b, np.reshape(action, (n, -1)), holder.scale, holder.mode, e, holder.band)
    _track(holder.base, total, action, holder.mode, e, holder.band)
    return total


def _check_observe(observe: Any) -> bool:
    if not isinstance(observe, (bool, np.bool_)):
        raise ValueError(f"residual observe must be true or false, got {observe!r}")
    return bool(observe)


def _check_band(band: Any) -> float:
    try:
        b = float(band)
    except (TypeError, ValueError):
        b = float("nan")
    if not (np.isfinite(b) and b > 0):
        raise ValueError(f"residual band must be a finite number > 0 (rad/s), got {band!r}")
    return b


def _error(obs: Any, n: int) -> np.ndarray:
    """The speed error [rad/s] ``(n, 1)`` from raw observations (their first column, ``Obs.ERROR``)."""
    o = np.asarray(obs, dtype=np.float32).reshape(n, -1)
    return o[:, Obs.ERROR : Obs.ERROR + 1] * np.float32(SPEED_SCALE)


def _gate_weight(error: np.ndarray, band: float) -> np.ndarray:
    """The gate's policy weight ``w = clip(|e| / band, 0, 1)`` ``(n, 1)``."""
    return np.minimum(np.abs(np.asarray(error, dtype=np.float32)) / np.float32(band), np.float32(1.0))


def _track(base: Any, total: np.ndarray, action: Any, mode: str, error: Any = None, band: float = DEFAULT_BAND) -> None:
    """Blend and gate modes: tell a base that can track (``baselines.lqi.LQI.track``) the applied action and
    the weight ``w`` the policy had in it, so its integrators follow while the policy is in charge (bumpless
    transfer)."""
    track = getattr(base, "track", None)
    if mode in ("add", "fade") or not callable(track):
        return
    if mode == "blend":
        w = _blend_weight(np.asarray(action, dtype=np.float32).reshape(total.shape[0], -1))
    else:
        w = _gate_weight(error, band)
    track(total.reshape(-1), w.reshape(-1))


def _blend_weight(action: np.ndarray) -> np.ndarray:
    """The policy's weight ``w = (clip(g, -1, 1) + 1) / 2`` ``(n, 1)`` from its actions ``(n, 2)`` = ``(u, g)``."""
    return (np.clip(action[:, 1:2], -1.0, 1.0) + np.float32(1.0)) * np.float32(0.5)


def _compose(
    base_action: Any, action: Any, scale: float, mode: str = "add", error: Any = None, band: float = DEFAULT_BAND
) -> np.ndarray:
    """The applied action ``(n, 1)`` in float32 from the base's ``(n, 1)`` and the policy's ``(n, k)``.

    ``add``: ``clip(a_base + scale a, -1, 1)``; ``blend``: ``clip((1 - w) a_base + w u, -1, 1)`` with
    ``(u, g) = clip(a, -1, 1)`` and ``w = (g + 1) / 2``; ``gate``: ``clip((1 - w) (a_base + scale a) + w a, -1, 1)``
    with ``a`` clipped to [-1, 1] and ``w = clip(|error| / band, 0, 1)`` (``error`` ``(n, 1)`` in rad/s); ``fade``:
    ``clip(a_base + scale w a, -1, 1)`` with the same ``w``. The one arithmetic of every wrapper and the controller.
    """
    b = np.asarray(base_action, dtype=np.float32)
    a = np.asarray(action, dtype=np.float32)
    if mode in ("gate", "fade"):
        if error is None:
            raise ValueError(f"a residual {mode} needs the speed error of each plant")
    if mode == "fade":
        return np.clip(b + np.float32(scale) * _gate_weight(error, band) * a[:, 0:1], -1.0, 1.0).astype(np.float32)
    if mode == "gate":
        u, w = np.clip(a[:, 0:1], -1.0, 1.0), _gate_weight(error, band)
        return np.clip((np.float32(1.0) - w) * (b + np.float32(scale) * u) + w * u, -1.0, 1.0).astype(np.float32)
    if mode == "blend":
        if a.shape[-1] != 2:
            raise ValueError(f"a residual blend needs two actions (u, g) per plant, got shape {a.shape}")
        u, w = np.clip(a[:, 0:1], -1.0, 1.0), _blend_weight(a)
        return np.clip((np.float32(1.0) - w) * b + w * u, -1.0, 1.0).astype(np.float32)
    return np.clip(b + scale * a, -1.0, 1.0).astype(np.float32)


try:
    from stable_baselines3.common.vec_env import VecEnvWrapper as _VecEnvWrapper
except ImportError:  # pragma: no cover - SB3 is a dependency of agents/
    _VecEnvWrapper = object  # type: ignore[assignment,misc]


class VecResidualAction(_VecEnvWrapper):  # type: ignore[misc,valid-type]
    """:class:`ResidualActionWrapper` over a batched VecEnv: one batched base PID for every plant.

    ``step_async(a)`` sends ``clip(a_pid(obs) + scale a, -1, 1)``, with ``obs`` the raw observation the
    wrapped VecEnv returned last (wrap it *inside* ``VecNormalize``); a finished episode resets its
    row of the PID's memory, as the single-env wrapper resets its PID at every ``reset``. The PID's
    memory is an attribute, so a checkpoint (``agents.checkpoint``) pickles it with the wrapper.
    """

    #: how the policy's action combines with the base's (a class default: a wrapper pickled in a checkpoint
    #: before the blend existed has no ``mode`` of its own, and resumes as ``add``)
    mode: str = "add"
    band: float = DEFAULT_BAND
    observe: bool = False
    _a_base: Any = None

    def __init__(
        self,
        venv: Any,
        base: str = "tuned_pid",
        scale: float = 0.3,
        gains: dict[str, float] | None = None,
        friction_compensation: float | None = None,
        task: dict[str, Any] | None = None,
        mode: str = "add",
        band: float = DEFAULT_BAND,
        observe: bool = False,
    ) -> None:
        space = _observed_space(venv.observation_space, base) if observe else None
        super().__init__(venv, observation_space=space, action_space=_policy_space(mode))
        self.base_name = base
        self.scale = float(scale)
        self.mode = mode
        self.band = _check_band(band)
        self.observe = _check_observe(observe)
        self.base = make_base(base, gains, friction_compensation, task, cfg=_env_config(venv))
        self._obs: Any = None

    def _arrive(self, obs: Any) -> Any:
        """New observations: the base acts on them now (its actions are kept for :meth:`step_async`)."""
        self._obs = obs
        self._a_base, _ = self.base.predict(obs, deterministic=True)
        return _with_base_features(self.base, obs, self._a_base) if self.observe else obs

    def reset(self) -> Any:
        self.base.reset()
        return self._arrive(self.venv.reset())

    def step_async(self, actions: np.ndarray) -> None:
        if self._obs is None:
            raise RuntimeError("VecResidualAction: call reset() before step()")
        self.venv.step_async(_act(self, _take_base_action(self), actions, self.num_envs))

    def step_wait(self) -> Any:
        obs, rewards, dones, infos = self.venv.step_wait()
        done = np.asarray(dones, dtype=bool)
        if done.any():
            if self.observe:
                self._observe_terminal(obs, done, infos)
            self.base.reset(done)
        return self._arrive(obs), rewards, dones, infos

    def _observe_terminal(self, obs: Any, done: np.ndarray, infos: list[dict[str, Any]]) -> None:
        """The finished episodes' last observations get their base features too (for the value bootstrap),
        from a copy of the base that acts on them (the base itself acts on the new episodes' first ones)."""
        import copy

        rows = [i for i in np.flatnonzero(done) if infos[i].get("terminal_observation") is not None]
        if not rows:
            return
        last = np.array(obs, dtype=np.float32, copy=True)
        for i in rows:
            last[i] = infos[i]["terminal_observation"]
        twin = copy.deepcopy(self.base)
        a, _ = twin.predict(last, deterministic=True)
        seen = _with_base_features(twin, last, a)
        for i in rows:
            infos[i]["terminal_observation"] = seen[i]
