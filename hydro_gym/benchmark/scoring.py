"""One scorer: a controller through a suite's episodes, per-episode metrics, and their aggregate.

:func:`run_suite` rolls one controller instance through every episode of a suite (one sub-env of a
:class:`hydro_gym.envs.HydroSpeedVectorEnv` per episode); :func:`score` gives an episode's metrics, computed
on the true signals, with the units in their names; :func:`aggregate` the mean, spreads, worst episode and
counts over seeds x episodes. The report, the benchmark's :func:`hydro_gym.benchmark.evaluate` and the lab
tools all score through these three functions.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from hydro_gym import metrics
from hydro_gym.benchmark.suites import LIMIT_CYCLE_FRACTION, LIMIT_CYCLE_WINDOW_S, Suite
from hydro_gym.controllers import rollout
from hydro_gym.envs import HydroSpeedVectorEnv

__all__ = ["WORST_OF", "run_suite", "score", "score_suite", "aggregate"]

Series = dict[str, np.ndarray]

#: Metrics whose worst episode is reported beside the mean (``row["worst"]``).
WORST_OF = ("itae", "overshoot_pct", "max_dip", "recovery_time_s", "rms_action_change", "final_peak_to_peak")


def run_suite(controller: Any, suite: Suite) -> list[Series]:
    """Every episode of ``suite`` through one controller instance, one sub-env per episode.

    With ``suite.preview`` the controller is handed the episodes' reference profiles (``set_references``).
    """
    env = HydroSpeedVectorEnv(num_envs=len(suite.episodes), **suite.env_kwargs)
    try:
        return rollout(env, controller, seed=suite.seeds, options=suite.episodes, preview=suite.preview)
    finally:
        env.close()


def score(s: Series, suite: Suite, i: int = 0) -> dict[str, float]:
    """Metrics of episode ``i`` (:func:`hydro_gym.metrics.episode_metrics`; |steady-state error|, settled).

    A pulse suite (``load``) adds ``recovered`` (1 if the speed is back in the 2 % band at the end) and the
    ``limit_cycle`` flag over the last ``LIMIT_CYCLE_WINDOW_S`` (after the pulse); a suite with ``cycle_metrics``
    (``noisy``, ``delayed``) the flag alone (on the 2 s step episodes, from 1.5 s). ``controller_ms_per_step`` is
    the median ``predict`` time.
    """
    out = {k: float(v) for k, v in metrics.episode_metrics(s, **suite.windows(i)).items()}
    out["steady_state_error"] = abs(out["steady_state_error"])
    out["settled"] = 0.0 if math.isnan(out.get("settling_time_s", math.nan)) else 1.0
    if suite.pulse_metrics:
        out["recovered"] = 0.0 if math.isnan(out.get("recovery_time_s", math.nan)) else 1.0
    if suite.pulse_metrics or suite.cycle_metrics:
        out.update(
            metrics.limit_cycle(
                s["time"], s["motor_speed"], s["reference"], window=LIMIT_CYCLE_WINDOW_S, threshold=LIMIT_CYCLE_FRACTION
            )
        )
    if "controller_ms" in s:
        # the median over steps: one slow first call (lazy initialisation) does not count
        out["controller_ms_per_step"] = float(
            np.median(s["controller_ms"][:-1] if s["controller_ms"].size > 1 else s["controller_ms"])
        )
    return out


def score_suite(controller: Any, suite: Suite) -> tuple[list[dict[str, float]], Series]:
    """Per-episode metrics of one controller on ``suite``, and the first episode's series."""
    series = run_suite(controller, suite)
    return [score(x, suite, i) for i, x in enumerate(series)], series[0]


def aggregate(per_seed: list[list[dict[str, float]]]) -> dict[str, Any]:
    """Mean, std over every episode (seeds x episodes), std of the per-seed means, worst episode, counts."""
    rows = [m for seed_rows in per_seed for m in seed_rows]
    keys = sorted({k for m in rows for k in m})
    mean, std, seed_std, worst = {}, {}, {}, {}
    for k in keys:
        v = np.array([m.get(k, math.nan) for m in rows], dtype=float)
        finite = v[np.isfinite(v)]
        mean[k] = float(finite.mean()) if finite.size else math.nan
        std[k] = float(finite.std()) if finite.size else math.nan
        seed_means = [
            np.nanmean([m.get(k, math.nan) for m in sr])
            if any(np.isfinite(m.get(k, math.nan)) for m in sr)
            else math.nan
            for sr in per_seed
        ]
        sm = np.array(seed_means, dtype=float)
        sm = sm[np.isfinite(sm)]
        seed_std[k] = float(sm.std()) if sm.size > 1 else 0.0
        if k in WORST_OF:
            worst[k] = float(finite.max()) if finite.size else math.nan
    return {
        "metrics": mean,
        "std": std,
        "std_over_seeds": seed_std,
        "worst": worst,
        "n": len(rows),
        "n_seeds": len(per_seed),
    }
