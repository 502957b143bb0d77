"""Time of one control decision of the sampled MPC, per plant, for one plant and for a batch, and where it goes.

Run: ``nice -n 10 python perf/bench_mpc.py`` (``--steps N`` decisions per run, default 300; ``--batch B``
plants of the batched run, default 20; ``--variants`` to time a subset; ``--sensors`` on the real drive's sensors,
:data:`hydro_gym.envs.config.SENSORS`, with the state estimator filtering them).

Each variant (adaptive, oracle, nominal) controls HydroSpeed-v0 envs through steps from rest: one plant
(the nominal plant, 0 -> 60 rad/s) and a batch of ``B`` plants (uniform in the training box, references
+-U(20, 80) rad/s, drawn from a seed of this script, not the benchmark's). Every ``predict`` call is timed;
the median, the 90th percentile and the maximum per plant are printed (a batch call's time divided by
``B``), with the median time of one ``env.step`` for reference (the ratio is what carries over between
machines: the target is a median decision within 1 ms on one core). The breakdown is the share of the
total time spent in the identifier (``KernelIdentifier.update``), the candidate generation (the reference's
future, the target angles, the candidate set, the plans and the robust hypotheses), the cost kernel (the
compiled rollouts) and the bookkeeping (the rest: decoding, the episode memory, choosing and committing
the plan). ``searched``: the share of decisions that searched the candidates (the others are lazy: settled
plants keeping a stationary law), ``search ms`` their median. Candidates: plans per decision in a transient /
near the set value with the plate at rest. The
rollouts run on the serial kernel (one core). The load average is printed too: on a shared machine the
absolute numbers inflate with it.
"""

from __future__ import annotations

import argparse
import os
import platform
import sys
import time
from collections.abc import Callable
from typing import Any

import numpy as np

sys.path.insert(0, os.path.join(os.path.dirname(os.path.abspath(__file__)), ".."))  # run from a checkout

from baselines import mpc  # noqa: E402
from hydro_gym.envs import HydroSpeedVectorEnv  # noqa: E402
from hydro_gym.envs.config import SENSORS, TaskConfig  # noqa: E402

PARTS = ("estimator", "identifier", "candidates", "cost kernel", "bookkeeping")
BATCH_SEED = 7_000  # the batched run's plants (not a benchmark seed)


def _timed(spent: dict[str, float], part: str, fn: Callable[..., Any]) -> Callable[..., Any]:
    def wrapper(*args: Any, **kwargs: Any) -> Any:
        t0 = time.perf_counter()
        try:
            return fn(*args, **kwargs)
        finally:
            spent[part] += time.perf_counter() - t0

    return wrapper


def _instrument(ctrl: mpc.SampledMPC) -> dict[str, float]:
    """Wrap the controller's parts in timers (on the instance only); the totals they accumulate [s]."""
    spent = dict.fromkeys(PARTS, 0.0)
    for name in ("observe", "transition"):
        setattr(ctrl.estimator, name, _timed(spent, "estimator", getattr(ctrl.estimator, name)))
    ctrl.ident.update = _timed(spent, "identifier", ctrl.ident.update)  # type: ignore[method-assign]
    for name in ("_future", "_target", "_choose", "_assemble", "_hypotheses"):
        setattr(ctrl, name, _timed(spent, "candidates", getattr(ctrl, name)))
    ctrl._score = _timed(spent, "cost kernel", ctrl._score)  # type: ignore[method-assign]
    return spent


def _episodes(n: int) -> list[dict[str, Any]]:
    cfg = TaskConfig()
    base = cfg.base_params
    if n == 1:
        plants = [(base.pump_speed_rad_s, base.bulk_modulus_pa, 60.0)]
    else:
        rng = np.random.default_rng(BATCH_SEED)
        plants = [
            (
                float(rng.uniform(*cfg.pump_speed_range)),
                float(rng.uniform(*cfg.bulk_modulus_range)),
                float(rng.uniform(20.0, 80.0) * rng.choice((-1.0, 1.0))),
            )
            for _ in range(n)
        ]
    return [
        {"pump_speed": p, "bulk_modulus": b, "reference": r, "load_torque": 0.0, "initial_state": [0.0] * 5}
        for p, b, r in plants
    ]


def time_variant(variant: str, steps: int, n: int, sensors: bool = False) -> dict[str, Any]:
    """Per-plant decision times [ms] (median, p90, max), env-step median [ms], candidate counts, breakdown [%].

    ``sensors``: the envs and the controller on :data:`hydro_gym.envs.config.SENSORS` (the estimator filters).
    """
    cond = {"conditions": SENSORS} if sensors else {}
    cfg = TaskConfig(**cond)
    opts = _episodes(n)
    env = HydroSpeedVectorEnv(num_envs=n, domain_randomization=False, episode_seconds=steps * cfg.dt + 1.0, **cond)

    def reset(ctrl: mpc.SampledMPC) -> Any:
        obs, info = env.reset(seed=0, options=opts[0])
        for i in range(1, n):
            mask = np.zeros(n, dtype=bool)
            mask[i] = True
            obs, _ = env.reset(options={**opts[i], "reset_mask": mask})
        ctrl.reset()
        ctrl.set_plants(np.array([o["pump_speed"] for o in opts]), np.array([o["bulk_modulus"] for o in opts]))
        return obs

    ctrl = mpc.SampledMPC(cfg, variant=variant, seed=0)
    ctrl.predict(reset(ctrl))  # warm-up: numba compiles (or loads its cache) on the first call
    obs = reset(ctrl)
    spent = _instrument(ctrl)
    decide, stepping, searched = [], [], []
    start = np.ones(n, dtype=bool)
    for _ in range(steps):
        t0 = time.perf_counter()
        action, _ = ctrl.predict(obs, episode_start=start)
        t1 = time.perf_counter()
        obs, *_ = env.step(action)
        t2 = time.perf_counter()
        start[:] = False
        decide.append(t1 - t0)
        stepping.append(t2 - t1)
        searched.append(not ctrl.skips.any())  # a lazy decision (settled plants keeping their law) skips the search
    env.close()
    d = 1e3 * np.array(decide) / n
    s = d[np.array(searched)]
    total = float(np.sum(decide))
    spent["bookkeeping"] = total - sum(spent[p] for p in PARTS[:-1])
    return {
        "median": float(np.median(d)),
        "p90": float(np.percentile(d, 90)),
        "max": float(d.max()),
        "searched": float(np.mean(searched)),
        "search_median": float(np.median(s)) if s.size else float("nan"),
        "step": 1e3 * float(np.median(stepping)) / n,
        "counts": f"{ctrl.n_cand}/{ctrl.n_settled_cand}",
        "share": {p: 100.0 * spent[p] / total for p in PARTS},
    }


def main() -> None:
    """Print the table."""
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--steps", type=int, default=300)
    ap.add_argument("--batch", type=int, default=20)
    ap.add_argument("--variants", nargs="+", default=list(mpc.VARIANTS), choices=mpc.VARIANTS)
    ap.add_argument("--sensors", action="store_true", help="the real drive's noisy, quantised sensors (SENSORS)")
    args = ap.parse_args()
    print(
        f"python {platform.python_version()}, {platform.processor() or platform.machine()}, "
        f"load average {os.getloadavg()[0]:.2f} on {os.cpu_count()} cores; ms per plant and decision"
        + ("; sensors: SENSORS (the estimator filtering)" if args.sensors else "; ideal sensors")
    )
    print(
        f"{'variant':10s} {'plants':>6s} {'candidates':>10s} {'median ms':>10s} {'p90 ms':>8s} {'max ms':>8s} "
        f"{'env step ms':>12s} {'ratio':>6s} {'searched':>8s} {'search ms':>9s}   "
        + " ".join(f"{p + ' %':>14s}" for p in PARTS)
    )
    for variant in args.variants:
        for n in (1, args.batch):
            r = time_variant(variant, args.steps, n, args.sensors)
            print(
                f"{variant:10s} {n:6d} {r['counts']:>10s} {r['median']:10.3f} {r['p90']:8.3f} {r['max']:8.3f} "
                f"{r['step']:12.4f} {r['median'] / r['step']:6.0f} {100 * r['searched']:7.0f}% "
                f"{r['search_median']:9.3f}   " + " ".join(f"{r['share'][p]:14.1f}" for p in PARTS)
            )


if __name__ == "__main__":
    main()
