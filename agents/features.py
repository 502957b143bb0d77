"""Precision features: what a policy needs to see the last fraction of a rad/s, appended to the observation.

The env's observation scales the speed error by 120 rad/s, so an error of 0.1 rad/s, which costs an
ITAE of about 0.2 rad s if it stays for the second half of an episode, is 8e-4 in the observation
(and smaller still after ``VecNormalize``): an MLP must amplify it by a factor of several hundred to act
on it. These features magnify the small errors and keep a short memory of them:

* ``tanh(e / error_scale)`` (``error_scale`` 0.5 rad/s): the error, zoomed, saturating at +-1;
* ``tanh(L / leak_scale)`` with the leaky integral ``L_k = exp(-dt / leak_tau) L_{k-1} + e_k dt``
  (``leak_tau`` 0.25 s, ``leak_scale`` 0.02 rad): the error of the last few tenths of a second, so a
  speed that sits 0.1 rad/s off for 0.2 s reads about 0.7. Unlike the env's integral (which carries
  the whole transient), it forgets a reference step within about a second.

Optionally (``history = k > 0``; default 0, off) a short history for identifying the plant (pump speed,
the flow gain; bulk modulus, the pressure stiffness), which a memoryless policy cannot tell apart:

* for the last ``k`` steps ``j = 0..k-1`` (``j = 0`` the current one), the one-step changes of motor speed
  and pump pressure, ``tanh(dw_{t-j} / speed_diff_scale)`` (1 rad/s per step) and
  ``tanh(dp_{t-j} / pressure_diff_scale)`` (0.2 MPa per step); then
* the ``k - 1`` actions before the one already in the observation, ``a_{t-2} .. a_{t-k}``
  (unless ``history_actions`` is false).

Optionally (``reference_rate_scale = s > 0``; default 0, off) the set value's change over the last step,
``tanh(dr / s)``, so a policy tells a moving set value from its plant's response (the observation carries only
the set value of this step); 0 at an episode's first observation.

Optionally (``settle_band = b > 0``; default 0, off) a true integral of the settled error, the one memory
that keeps growing while a stuck swashplate leaves an offset:

* ``S / settle_limit`` with ``S_k = clip(S_{k-1} + e_k dt, -settle_limit, settle_limit)`` while
  ``|e_k| < b``, and ``S_k = 0`` while ``|e_k| >= b`` (so a transient never winds it up, and a new
  set value starts it afresh). Constant observations map to a constant action, and a constant voltage
  below the swashplate's breakaway leaves a constant offset: the leaky integral settles at ``e leak_tau``
  and so do the other features, a fixed point. ``S`` ramps instead, as a PI controller's integral does,
  until the plate moves (``settle_limit`` 0.02 rad: an offset of 0.05 rad/s saturates it in 0.4 s).

All are 0 where the episode has no such step yet (its first observation has no change), and the history
is reset with the integral. ``history = 0`` appends nothing more: the observation is exactly the 11
numbers it always was, and ``to_dict`` omits the history settings, so ``run.json`` is unchanged.

The same transform runs in training (:class:`VecPrecisionFeatures` on a batched VecEnv,
:class:`PrecisionFeatures` on a single env) and in evaluation (:class:`FeatureController`, around the
loaded policy), and its settings are recorded in the run's ``run.json`` (``"features"``), so they cannot
drift apart. The memory ``L`` is reset at every episode start. The env itself is unchanged.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass
from typing import Any

import gymnasium
import numpy as np

from hydro_gym.controllers import BatchController, reset_controller
from hydro_gym.envs.spec import OBS_SIZE, PRESSURE_SCALE, SPEED_SCALE, Obs

__all__ = [
    "FeatureSpec",
    "n_features",
    "PrecisionFeatures",
    "VecPrecisionFeatures",
    "FeatureController",
    "N_FEATURES",
]

#: The features without history (the error zoomed, the leaky integral); :attr:`FeatureSpec.n_features`
#: adds the history's.
N_FEATURES = 2
_FLOATS = ("error_scale", "leak_tau", "leak_scale", "dt")
_HISTORY_FLOATS = ("speed_diff_scale", "pressure_diff_scale")
_SETTLE_FLOATS = ("settle_band", "settle_limit")
_RATE_FLOATS = ("reference_rate_scale",)


@dataclass(frozen=True)
class FeatureSpec:
    """Settings of the precision features (recorded in ``run.json`` as ``"features"``)."""

    error_scale: float = 0.5  # rad/s
    leak_tau: float = 0.25  # s
    leak_scale: float = 0.02  # rad
    dt: float = 0.005  # s, the env's control period
    history: int = 0  # steps of speed/pressure changes (and actions) appended; 0: none
    speed_diff_scale: float = 1.0  # rad/s per step
    pressure_diff_scale: float = 2.0e5  # Pa per step
    history_actions: bool = True  # with history: also the k-1 earlier actions
    settle_band: float = 0.0  # rad/s, the settled-error integral integrates while |e| < this; 0: off
    settle_limit: float = 0.02  # rad, its clamp and scale
    reference_rate_scale: float = 0.0  # rad/s per step, the set value's change per step zoomed; 0: off

    def __post_init__(self) -> None:
        for name in _FLOATS + _HISTORY_FLOATS + _SETTLE_FLOATS + _RATE_FLOATS:
            v = getattr(self, name)
            ok = isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v)
            zero_ok = name in ("settle_band", "reference_rate_scale")
            if not (ok and (v >= 0 if zero_ok else v > 0)):
                kind = "a non-negative" if zero_ok else "a positive"
                raise ValueError(f"features: {name} must be {kind} number, got {v!r}")
        h = self.history
        if not (isinstance(h, int) and not isinstance(h, bool) and 0 <= h <= 64):
            raise ValueError(f"features: history must be an integer in 0..64, got {h!r}")
        if not isinstance(self.history_actions, bool):
            raise ValueError(f"features: history_actions must be true or false, got {self.history_actions!r}")

    @property
    def n_features(self) -> int:
        """How many numbers the features append to the env's observation."""
        k = self.history
        history = 2 * k + (k - 1 if self.history_actions else 0) if k else 0
        return N_FEATURES + history + (self.settle_band > 0) + (self.reference_rate_scale > 0)

    def to_dict(self) -> dict[str, Any]:
        d = asdict(self)
        if not self.history:  # the settings of a spec without history, as they were before it existed
            for k in ("history", "history_actions", *_HISTORY_FLOATS):
                del d[k]
        if not self.settle_band:  # ... and without the settled-error integral
            for k in _SETTLE_FLOATS:
                del d[k]
        if not self.reference_rate_scale:  # ... and without the set value's rate
            del d["reference_rate_scale"]
        return d

    @classmethod
    def from_dict(cls, d: dict[str, Any] | None) -> FeatureSpec:
        if not d:
            return cls()
        unknown = set(d) - {*_FLOATS, *_HISTORY_FLOATS, *_SETTLE_FLOATS, *_RATE_FLOATS, "history", "history_actions"}
        if unknown:
            raise ValueError(f"features: unknown setting(s) {sorted(unknown)}")
        kw: dict[str, Any] = {}
        for k, v in d.items():
            if k in ("history", "history_actions"):
                continue
            try:
                kw[k] = float(v)
            except (TypeError, ValueError):
                raise ValueError(f"features: {k} must be a number, got {v!r}") from None
        if "history_actions" in d:
            kw["history_actions"] = d["history_actions"]
        if "history" in d:
            h = d["history"]
            if isinstance(h, float) and h.is_integer():
                h = int(h)
            kw["history"] = h
        return cls(**kw)


def n_features(features: FeatureSpec | dict[str, Any] | None) -> int:
    """The number of feature entries of a run's ``"features"`` record (0 without features)."""
    if not features:
        return 0
    spec = features if isinstance(features, FeatureSpec) else FeatureSpec.from_dict(features)
    return spec.n_features


class _Transform:
    """The batched transform with its memory: ``obs (n, m) -> (n, m + spec.n_features)``, ``m >= 9`` (the env's
    9).

    The memory (``state``) is a dict of row arrays: ``leak`` (the leaky integral), and with history ``last``
    (the previous observation's speed [rad/s] and pressure [Pa]), ``have`` (whether there is one), ``diffs``
    (``(n, k, 2)``, the last ``k`` scaled changes, newest first) and ``acts`` (``(n, k)``, the last ``k``
    observations' previous actions, newest first); with ``settle_band`` ``settle`` (the settled-error integral).
    """

    def __init__(self, spec: FeatureSpec) -> None:
        self.spec = spec
        self.decay = math.exp(-spec.dt / spec.leak_tau)
        self.state: dict[str, np.ndarray] | None = None

    @property
    def leak(self) -> np.ndarray | None:
        return None if self.state is None else self.state["leak"]

    def fresh(self, n: int) -> dict[str, np.ndarray]:
        """The memory of ``n`` rows at an episode start."""
        state = {"leak": np.zeros(n)}
        if self.spec.settle_band:
            state["settle"] = np.zeros(n)
        if self.spec.reference_rate_scale:
            state["ref"] = np.zeros(n)
            state["have_ref"] = np.zeros(n, dtype=bool)
        k = self.spec.history
        if k:
            state |= {
                "last": np.zeros((n, 2)),
                "have": np.zeros(n, dtype=bool),
                "diffs": np.zeros((n, k, 2)),
                "acts": np.zeros((n, k)),
            }
        return state

    def reset(self, mask: Any = None) -> None:
        if mask is None or self.state is None:
            self.state = None
        else:
            m = np.asarray(mask, dtype=bool).reshape(-1)
            for v in self.state.values():
                v[m] = 0

    def rows(self, idx: Any) -> dict[str, np.ndarray]:
        """A copy of the memory of the rows ``idx``."""
        assert self.state is not None
        return {k: v[idx] for k, v in self.state.items()}

    def extend(self, obs: np.ndarray, state: dict[str, np.ndarray]) -> tuple[np.ndarray, dict[str, np.ndarray]]:
        """Observations ``(n, 9)`` with their features appended, and the updated memory (``state`` is not changed)."""
        sp = self.spec
        e = obs[:, Obs.ERROR].astype(np.float64) * SPEED_SCALE
        leak = self.decay * state["leak"] + e * sp.dt
        f = [np.tanh(e / sp.error_scale), np.tanh(leak / sp.leak_scale)]
        new = {"leak": leak}
        k = sp.history
        if k:
            now = np.stack(
                [obs[:, Obs.MOTOR_SPEED].astype(np.float64) * SPEED_SCALE,
                 obs[:, Obs.PRESSURE].astype(np.float64) * PRESSURE_SCALE],
                axis=1,
            )  # fmt: skip
            have = state["have"]
            d = np.where(have[:, None], now - state["last"], 0.0)
            d = np.tanh(d / np.array([sp.speed_diff_scale, sp.pressure_diff_scale]))
            diffs = np.concatenate([d[:, None, :], state["diffs"][:, :-1, :]], axis=1)
            acts = np.concatenate([obs[:, Obs.PREV_ACTION, None].astype(np.float64), state["acts"][:, :-1]], axis=1)
            new |= {"last": now, "have": np.ones_like(have), "diffs": diffs, "acts": acts}
            f += [diffs[:, j, i] for j in range(k) for i in range(2)]
            if sp.history_actions:
                f += [acts[:, j] for j in range(1, k)]
        if sp.settle_band:
            lim = sp.settle_limit
            settle = np.where(np.abs(e) < sp.settle_band, np.clip(state["settle"] + e * sp.dt, -lim, lim), 0.0)
            new["settle"] = settle
            f.append(settle / lim)
        if sp.reference_rate_scale:
            ref = obs[:, Obs.REFERENCE].astype(np.float64) * SPEED_SCALE
            rate = np.where(state["have_ref"], ref - state["ref"], 0.0)
            new |= {"ref": ref, "have_ref": np.ones_like(state["have_ref"])}
            f.append(np.tanh(rate / sp.reference_rate_scale))
        feats = np.stack(f, axis=1)
        return np.concatenate([obs, feats.astype(np.float32)], axis=1), new

    def __call__(self, obs: Any) -> np.ndarray:
        o = np.asarray(obs, dtype=np.float32)
        o2 = o[None] if o.ndim == 1 else o  # rows may be wider than 9: a residual's base features follow
        if o2.ndim != 2 or o2.shape[1] < OBS_SIZE:
            raise ValueError(f"precision features: observations need {OBS_SIZE} columns or more, got shape {o.shape}")
        if self.state is None or self.state["leak"].shape[0] != o2.shape[0]:
            self.state = self.fresh(o2.shape[0])
        out, self.state = self.extend(o2, self.state)
        return out[0] if o.ndim == 1 else out


def _space(base: gymnasium.spaces.Box, spec: FeatureSpec) -> gymnasium.spaces.Box:
    low = np.concatenate([base.low, -np.ones(spec.n_features, dtype=base.dtype)])
    high = np.concatenate([base.high, np.ones(spec.n_features, dtype=base.dtype)])
    return gymnasium.spaces.Box(low, high, dtype=base.dtype)


class PrecisionFeatures(gymnasium.ObservationWrapper):
    """Single env: append the precision features to every observation (memory reset at ``reset``)."""

    def __init__(self, env: gymnasium.Env, spec: FeatureSpec | dict[str, Any] | None = None) -> None:
        super().__init__(env)
        # a dict: the settings as rl-zoo3's env_wrapper gives them (agents/rl_zoo3.yml)
        self.transform = _Transform(spec if isinstance(spec, FeatureSpec) else FeatureSpec.from_dict(spec))
        self.observation_space = _space(env.observation_space, self.transform.spec)  # type: ignore[arg-type]

    def reset(self, **kwargs: Any) -> tuple[Any, dict[str, Any]]:
        self.transform.reset()
        return super().reset(**kwargs)

    def observation(self, observation: Any) -> Any:
        return self.transform(observation)


try:
    from stable_baselines3.common.vec_env import VecEnvWrapper as _VecEnvWrapper
except ImportError:  # pragma: no cover - SB3 is a dependency of agents/
    _VecEnvWrapper = object  # type: ignore[assignment,misc]


class VecPrecisionFeatures(_VecEnvWrapper):  # type: ignore[misc,valid-type]
    """Batched VecEnv: the same features; a finished episode resets its row before its new first observation.

    SB3's auto-reset returns the next episode's first observation for a finished env, and keeps the
    last one in ``infos[i]["terminal_observation"]``, which gets the features of the finished episode.
    """

    def __init__(self, venv: Any, spec: FeatureSpec | None = None) -> None:
        spec = spec or FeatureSpec()
        super().__init__(venv, observation_space=_space(venv.observation_space, spec))
        self.transform = _Transform(spec)

    def reset(self) -> Any:
        self.transform.reset()
        return self.transform(self.venv.reset())

    def step_wait(self) -> Any:
        obs, rewards, dones, infos = self.venv.step_wait()
        dones_b = np.asarray(dones, dtype=bool)
        if dones_b.any():
            # the finished episodes' last observations continue their memory
            assert self.transform.state is not None
            rows = [i for i in np.flatnonzero(dones_b) if infos[i].get("terminal_observation") is not None]
            if rows:
                terms = np.stack([np.asarray(infos[i]["terminal_observation"], dtype=np.float32) for i in rows])
                extended, _ = self.transform.extend(terms, self.transform.rows(rows))
                for i, t in zip(rows, extended, strict=True):
                    infos[i]["terminal_observation"] = t
            self.transform.reset(dones_b)
        return self.transform(obs), rewards, dones, infos


class FeatureController(BatchController):
    """Controller protocol: the precision features in front of a policy that was trained with them (batched).

    Args:
        policy: the policy (``predict(obs, deterministic=...)``) that sees the observations with the features.
        spec: the features' settings, as the run recorded them (``run.json``'s ``"features"``).
        name: a label for reports.
    """

    #: rows of the env's observation, or wider (a residual's base features follow it)
    obs_width = None

    def __init__(self, policy: Any, spec: FeatureSpec, name: str = "features") -> None:
        self.policy = policy
        self.transform = _Transform(spec)
        self.name = name

    @property
    def vecnormalize(self) -> Any:
        """The wrapped policy's observation statistics (``SB3Controller.vecnormalize``), if any."""
        return getattr(self.policy, "vecnormalize", None)

    @property
    def model(self) -> Any:
        """The wrapped policy's SB3 model, if any."""
        return getattr(self.policy, "model", None)

    def _resize(self, n: int) -> None:
        self.transform.reset()
        reset_controller(self.policy, None)

    def _forget(self, mask: Any) -> None:
        """Forget the leaky integral and the history (of the rows in ``mask``; None: all), and the policy's memory."""
        self.transform.reset(mask)
        reset_controller(self.policy, mask)

    def act(self, obs: np.ndarray, deterministic: bool = True) -> Any:
        """The policy's actions on the observations with the features appended."""
        action, _ = self.policy.predict(self.transform(obs), deterministic=deterministic)
        return action
