"""Training schedules as SB3 callbacks (used by ``train.py`` and, through its ``callback`` key, by rl-zoo3)."""

from __future__ import annotations

import math

import torch
from stable_baselines3.common.callbacks import BaseCallback

__all__ = ["StdSchedule"]


class StdSchedule(BaseCallback):
    """PPO's exploration std annealed log-linearly from ``std0`` to ``std1`` over ``total`` steps (not learned).

    The policy's ``log_std`` parameter is frozen and set at every rollout start from ``num_timesteps``
    alone, so a resumed run sets the same values as an uninterrupted one. Why: the learned std of PPO on
    HydroSpeed settled at 0.04-0.05 (about 1 V), the width of the swashplate's stick band, so the
    stochastic policy had the noise dither the plate loose and its deterministic version stuck off the set
    value; annealed to 0.01 (0.24 V) the policy has to move the plate itself (``agents/README.md``).

    rl-zoo3 (``callback`` in ``agents/rl_zoo3*.yml``)::

        callback:
          - agents.schedules.StdSchedule: {std0: 0.6065, std1: 0.01, total: 4000000}
    """

    def __init__(self, std0: float, std1: float, total: int | float, verbose: int = 0) -> None:
        super().__init__(verbose)
        if not (std0 > 0 and std1 > 0 and total >= 1):
            raise ValueError(f"StdSchedule needs std0 > 0, std1 > 0, total >= 1; got {std0}, {std1}, {total}")
        self.log0, self.log1, self.total = math.log(std0), math.log(std1), int(total)

    def std_at(self, steps: int) -> float:
        """The std set at ``steps`` env steps."""
        frac = min(steps / self.total, 1.0)
        return math.exp(self.log0 + frac * (self.log1 - self.log0))

    def _on_training_start(self) -> None:
        self.model.policy.log_std.requires_grad_(False)  # type: ignore[union-attr,operator]
        self._set()

    def _on_rollout_start(self) -> None:
        self._set()

    def _set(self) -> None:
        with torch.no_grad():
            self.model.policy.log_std.fill_(math.log(self.std_at(self.num_timesteps)))  # type: ignore[union-attr,operator]

    def _on_step(self) -> bool:
        return True
