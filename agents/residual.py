"""Residual RL: the agent learns a correction on top of a PID baseline.

``action = clip(a_pid(obs) + scale * a_policy(obs), -1, 1)``. The policy starts near zero, so the
agent starts at the PID's performance and only has to learn what the PID gets wrong (the hydraulic
resonance, the plant spread). The same composition is used for training (:class:`ResidualActionWrapper`,
an env wrapper) and for evaluation (:class:`ResidualController`), so they cannot drift apart.

Bases (by name, so a saved agent can rebuild its base): ``tuned_pid`` (``CascadePID`` with
``baselines/tuned_gains.json``), ``tuned_pid_robust`` (``baselines/tuned_gains_robust.json``) and
``default_pid`` (``CascadePID`` with its default gains).
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import gymnasium
import numpy as np

__all__ = ["BASES", "base_gains", "make_base", "ResidualActionWrapper", "ResidualController"]


def _tuned() -> dict[str, float]:
    from baselines import tune

    return tune.load_tuned_gains().to_dict()


def _tuned_robust() -> dict[str, float]:
    from baselines import tune

    return tune.load_tuned_gains(tune.GAINS_PATH.with_name("tuned_gains_robust.json")).to_dict()


def _default() -> dict[str, float]:
    from baselines import pid

    return pid.CascadeGains().to_dict()


#: Where each base's gains come from when an agent is trained; the gains are then recorded in the
#: agent's ``run.json``, so a later re-tune of ``tuned_gains.json`` does not change a trained agent.
BASES: dict[str, Callable[[], dict[str, float]]] = {
    "tuned_pid": _tuned,
    "tuned_pid_robust": _tuned_robust,
    "default_pid": _default,
}


def base_gains(name: str) -> dict[str, float]:
    """The current gains of base ``name``."""
    try:
        return BASES[name]()
    except KeyError:
        raise ValueError(f"unknown residual base {name!r}; choose one of {sorted(BASES)}") from None


def make_base(name: str, gains: dict[str, float] | None = None) -> Any:
    """A fresh ``CascadePID`` base: the recorded ``gains``, or the current gains of base ``name``."""
    from baselines import pid

    return pid.CascadePID(pid.CascadeGains.from_dict(gains if gains is not None else base_gains(name)))


class ResidualActionWrapper(gymnasium.Wrapper):
    """Env wrapper: the agent's action is added (times ``scale``) to the base controller's action.

    The observation is unchanged (the agent sees what the PID sees); the base controller is reset
    at every episode start.
    """

    def __init__(
        self, env: gymnasium.Env, base: str = "tuned_pid", scale: float = 0.3, gains: dict[str, float] | None = None
    ) -> None:
        super().__init__(env)
        self.base_name = base
        self.scale = float(scale)
        self.base = make_base(base, gains)
        self._obs: np.ndarray | None = None

    def reset(self, **kwargs: Any) -> tuple[Any, dict[str, Any]]:
        self.base.reset()
        obs, info = self.env.reset(**kwargs)
        self._obs = obs
        return obs, info

    def step(self, action: Any) -> tuple[Any, float, bool, bool, dict[str, Any]]:
        base_action, _ = self.base.predict(self._obs, deterministic=True)
        total = np.clip(
            np.asarray(base_action, dtype=np.float32).reshape(-1)
            + self.scale * np.asarray(action, dtype=np.float32).reshape(-1),
            -1.0,
            1.0,
        )
        obs, reward, terminated, truncated, info = self.env.step(total.astype(np.float32))
        self._obs = obs
        return obs, float(reward), terminated, truncated, info


class ResidualController:
    """Controller protocol: a base controller plus ``scale`` times a learned policy (batched like both)."""

    batched = True

    def __init__(self, base: Any, policy: Any, scale: float, name: str = "residual") -> None:
        self.base = base
        self.policy = policy
        self.scale = float(scale)
        self.name = name

    def reset(self, mask: Any = None) -> None:
        """Reset the base controller's memory (the policy has none)."""
        self.base.reset(mask)

    def predict(self, obs: Any, state: Any = None, episode_start: Any = None, deterministic: bool = True):
        """``clip(a_base + scale a_policy, -1, 1)``."""
        a_base, _ = self.base.predict(obs, state=None, episode_start=episode_start, deterministic=True)
        a_pol, _ = self.policy.predict(obs, deterministic=deterministic)
        a = np.clip(np.asarray(a_base, dtype=np.float32) + self.scale * np.asarray(a_pol, dtype=np.float32), -1, 1)
        return a.astype(np.float32), state
