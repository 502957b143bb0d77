"""Time of one control decision of the sampled MPC for one plant, beside one env step.

Run: ``nice -n 10 python perf/bench_mpc.py`` (``--steps N`` decisions per variant, default 200).

Each variant (adaptive, oracle, nominal) controls one HydroSpeed-v0 env through a step from rest
(nominal plant, 0 -> 60 rad/s); every ``predict`` call is timed, and the median, the 90th
percentile and the maximum are printed (candidates: plans per decision in a transient / near the
set value with the plate at rest, where most decisions fall), with the median time of one
``env.step`` of the same run for reference (the ratio is what carries over between machines: the
target is a decision within the 5 ms control period on one core, the goal 1 ms). The rollouts run
on the serial kernel (one core). The load average is printed too: on a shared machine the absolute
numbers inflate with it.
"""

from __future__ import annotations

import argparse
import os
import platform
import sys
import time

import numpy as np

sys.path.insert(0, os.path.join(os.path.dirname(os.path.abspath(__file__)), ".."))  # run from a checkout

from baselines import mpc  # noqa: E402
from hydro_gym.envs import make  # noqa: E402
from hydro_gym.envs.config import TaskConfig  # noqa: E402


def time_variant(variant: str, steps: int) -> tuple[float, float, float, float, str]:
    """Median, p90 and max decision time [ms], median env-step time [ms], candidate counts (transient/settled)."""
    cfg = TaskConfig()
    ctrl = mpc.SampledMPC(cfg, variant=variant, seed=0)
    env = make("HydroSpeed-v0", domain_randomization=False)
    base = cfg.base_params
    opts = {
        "pump_speed": base.pump_speed_rad_s,
        "bulk_modulus": base.bulk_modulus_pa,
        "reference": 60.0,
        "load_torque": 0.0,
        "initial_state": [0.0] * 5,
    }
    # warm-up: numba compiles (or loads its cache) on the first call
    obs, _ = env.reset(seed=0, options=opts)
    ctrl.predict(obs)
    obs, _ = env.reset(seed=0, options=opts)
    ctrl.reset()
    ctrl.set_plants(np.array([base.pump_speed_rad_s]), np.array([base.bulk_modulus_pa]))
    decide, stepping = [], []
    start = np.ones(1, dtype=bool)
    for _ in range(steps):
        t0 = time.perf_counter()
        action, _ = ctrl.predict(obs, episode_start=start)
        t1 = time.perf_counter()
        obs, _, term, trunc, _ = env.step(action)
        t2 = time.perf_counter()
        start[:] = False
        decide.append(t1 - t0)
        stepping.append(t2 - t1)
        if term or trunc:
            obs, _ = env.reset(seed=0, options=opts)
            start[:] = True
    d = 1e3 * np.array(decide)
    counts = f"{ctrl.n_cand}/{ctrl.n_settled_cand}"
    return float(np.median(d)), float(np.percentile(d, 90)), float(d.max()), 1e3 * float(np.median(stepping)), counts


def main() -> None:
    """Print the table."""
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--steps", type=int, default=200)
    args = ap.parse_args()
    print(
        f"python {platform.python_version()}, {platform.processor() or platform.machine()}, "
        f"load average {os.getloadavg()[0]:.2f} on {os.cpu_count()} cores"
    )
    print(
        f"{'variant':10s} {'candidates':>10s} {'median ms':>10s} {'p90 ms':>8s} {'max ms':>8s} "
        f"{'env step ms':>12s} {'ratio':>8s}"
    )
    for variant in mpc.VARIANTS:
        med, p90, mx, step, k = time_variant(variant, args.steps)
        print(f"{variant:10s} {k:>10s} {med:10.3f} {p90:8.3f} {mx:8.3f} {step:12.4f} {med / step:8.0f}")


if __name__ == "__main__":
    main()
