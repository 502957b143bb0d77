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

from hydro_gym.envs.spec import OBS_SIZE, SPEED_SCALE, Obs

__all__ = [
    "FeatureSpec",
    "PrecisionFeatures",
    "VecPrecisionFeatures",
    "FeatureController",
    "N_FEATURES",
]

N_FEATURES = 2


@dataclass(frozen=True)
class FeatureSpec:
    """Settings of the precision features (recorded in ``run.json`` as ``"features"``)."""

    error_scale: float = 0.5  # rad/s
    leak_tau: float = 0.25  # s
    leak_scale: float = 0.02  # rad
    dt: float = 0.005  # s, the env's control period

    def __post_init__(self) -> None:
        for name in ("error_scale", "leak_tau", "leak_scale", "dt"):
            v = getattr(self, name)
            if not (isinstance(v, (int, float)) and math.isfinite(v) and v > 0):
                raise ValueError(f"features: {name} must be a positive number, got {v!r}")

    def to_dict(self) -> dict[str, float]:
        return asdict(self)

    @classmethod
    def from_dict(cls, d: dict[str, Any] | None) -> FeatureSpec:
        if not d:
            return cls()
        unknown = set(d) - {"error_scale", "leak_tau", "leak_scale", "dt"}
        if unknown:
            raise ValueError(f"features: unknown setting(s) {sorted(unknown)}")
        return cls(**{k: float(v) for k, v in d.items()})


class _Transform:
    """The batched transform with its memory: ``obs (n, 9) -> (n, 11)``."""

    def __init__(self, spec: FeatureSpec) -> None:
        self.spec = spec
        self.decay = math.exp(-spec.dt / spec.leak_tau)
        self.leak: np.ndarray | None = None

    def reset(self, mask: Any = None) -> None:
        if mask is None or self.leak is None:
            self.leak = None
        else:
            self.leak[np.asarray(mask, dtype=bool).reshape(-1)] = 0.0

    def extend(self, obs: np.ndarray, leak: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Observations ``(n, 9)`` with their features appended, and the updated leaky integrals (no memory kept)."""
        e = obs[:, Obs.ERROR].astype(np.float64) * SPEED_SCALE
        leak = self.decay * leak + e * self.spec.dt
        f = np.stack([np.tanh(e / self.spec.error_scale), np.tanh(leak / self.spec.leak_scale)], axis=1)
        return np.concatenate([obs, f.astype(np.float32)], axis=1), leak

    def __call__(self, obs: Any) -> np.ndarray:
        o = np.asarray(obs, dtype=np.float32)
        o2 = o.reshape(-1, OBS_SIZE)
        if self.leak is None or self.leak.shape[0] != o2.shape[0]:
            self.leak = np.zeros(o2.shape[0])
        out, self.leak = self.extend(o2, self.leak)
        return out[0] if o.ndim == 1 else out


def _space(base: gymnasium.spaces.Box) -> gymnasium.spaces.Box:
    low = np.concatenate([base.low, -np.ones(N_FEATURES, dtype=base.dtype)])
    high = np.concatenate([base.high, np.ones(N_FEATURES, dtype=base.dtype)])
    return gymnasium.spaces.Box(low, high, dtype=base.dtype)


class PrecisionFeatures(gymnasium.ObservationWrapper):
    """Single env: append the precision features to every observation (memory reset at ``reset``)."""

    def __init__(self, env: gymnasium.Env, spec: FeatureSpec | dict[str, Any] | None = None) -> None:
        super().__init__(env)
        # a dict: the settings as rl-zoo3's env_wrapper gives them (agents/rl_zoo3.yml)
        self.transform = _Transform(spec if isinstance(spec, FeatureSpec) else FeatureSpec.from_dict(spec))
        self.observation_space = _space(env.observation_space)  # type: ignore[arg-type]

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
        super().__init__(venv, observation_space=_space(venv.observation_space))
        self.transform = _Transform(spec or FeatureSpec())

    def reset(self) -> Any:
        self.transform.reset()
        return self.transform(self.venv.reset())

    def step_wait(self) -> Any:
        obs, rewards, dones, infos = self.venv.step_wait()
        dones_b = np.asarray(dones, dtype=bool)
        if dones_b.any():
            # the finished episodes' last observations continue their memory
            assert self.transform.leak is not None
            rows = [i for i in np.flatnonzero(dones_b) if infos[i].get("terminal_observation") is not None]
            if rows:
                terms = np.stack([np.asarray(infos[i]["terminal_observation"], dtype=np.float32) for i in rows])
                extended, _ = self.transform.extend(terms, self.transform.leak[rows])
                for i, t in zip(rows, extended, strict=True):
                    infos[i]["terminal_observation"] = t
            self.transform.reset(dones_b)
        return self.transform(obs), rewards, dones, infos


class FeatureController:
    """Controller protocol: the precision features in front of a policy that was trained with them (batched)."""

    batched = True

    def __init__(self, policy: Any, spec: FeatureSpec | None = None, name: str = "features") -> None:
        self.policy = policy
        self.transform = _Transform(spec or FeatureSpec())
        self.name = name

    @property
    def vecnormalize(self) -> Any:
        """The wrapped policy's observation statistics (``SB3Controller.vecnormalize``), if any."""
        return getattr(self.policy, "vecnormalize", None)

    @property
    def model(self) -> Any:
        """The wrapped policy's SB3 model, if any."""
        return getattr(self.policy, "model", None)

    def reset(self, mask: Any = None) -> None:
        """Forget the leaky integral (of the rows in ``mask``)."""
        self.transform.reset(mask)
        if hasattr(self.policy, "reset"):
            self.policy.reset(mask)

    def predict(self, obs: Any, state: Any = None, episode_start: Any = None, deterministic: bool = True):
        return self.policy.predict(self.transform(obs), deterministic=deterministic)
