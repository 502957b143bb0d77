"""The sampled MPC's shortcuts change no number: the pruned cost kernel, and the lazy decisions of settled plants.

Plants here are chosen by hand, never from the report's held-out seed.
"""

from __future__ import annotations

from dataclasses import replace
from typing import Any

import numpy as np

from baselines import mpc
from baselines.mpc_tuning import default_tuning
from hydro_gym.controllers import rollout
from hydro_gym.envs import HydroSpeedVectorEnv
from hydro_gym.envs.config import TaskConfig

PLANTS = [(160.0, 1.5e9, 55.0), (240.0, 4.5e9, -40.0)]


class Unpruned(mpc.SampledMPC):
    """Rolls every plan out to the end (the search before pruning)."""

    def _score(
        self, ctx: Any, kind: Any, v: Any, gain: Any, off: Any, per_plant: int, prune: bool = False, n_hyp: int = 1
    ) -> Any:
        return super()._score(ctx, kind, v, gain, off, per_plant, prune=False, n_hyp=n_hyp)


def _run(ctrl: mpc.SampledMPC, seconds: float) -> list[dict[str, np.ndarray]]:
    opts = [
        {"pump_speed": p, "bulk_modulus": b, "reference": r, "load_torque": 0.0, "initial_state": [0.0] * 5}
        for p, b, r in PLANTS
    ]
    env = HydroSpeedVectorEnv(num_envs=len(opts), domain_randomization=False, episode_seconds=seconds)
    return rollout(env, ctrl, seed=[1, 2], options=opts)


def test_pruned_search_chooses_exactly_what_the_full_search_chooses():
    """Every cost term is non-negative, so stopping a rollout above the best complete cost keeps the argmin."""
    cfg = TaskConfig()
    full = _run(Unpruned(cfg, "adaptive"), 0.4)
    pruned = _run(mpc.SampledMPC(cfg, "adaptive"), 0.4)
    for a, b in zip(full, pruned, strict=True):
        np.testing.assert_array_equal(a["action"], b["action"])


def test_lazy_decisions_leave_the_episode_unchanged_and_skip_most_searches():
    """A settled plant that keeps a stationary law skips up to three searches in a row; the motor speed is the
    same, bit for bit, as with a search at every decision (the plate is stuck, the search would keep the law)."""
    cfg = TaskConfig()
    lazy = mpc.SampledMPC(cfg, "adaptive")
    searched: list[int] = []
    score_plans = lazy._score_plans

    def counting(*args: Any, **kwargs: Any) -> Any:
        searched.append(1)
        return score_plans(*args, **kwargs)

    lazy._score_plans = counting  # type: ignore[method-assign]
    eager = mpc.SampledMPC(cfg, "adaptive", tuning=replace(default_tuning("adaptive"), lazy_skips=0))
    seconds = 1.0
    a, b = _run(lazy, seconds), _run(eager, seconds)
    for x, y in zip(a, b, strict=True):
        np.testing.assert_array_equal(x["motor_speed"], y["motor_speed"])
        np.testing.assert_array_equal(x["pressure"], y["pressure"])
    decisions = int(round(seconds / cfg.dt))
    assert len(searched) < 0.6 * decisions  # both plants settle within 0.3 s; then 3 of 4 decisions are lazy
