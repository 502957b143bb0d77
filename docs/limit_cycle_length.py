"""Whether a controller's limit cycles on the ``delayed`` suite last: the same episodes run longer.

The numbers of the issue-25 note on the box-tuned PID (its 65 % limit cycles under an untold delay):

    python docs/limit_cycle_length.py tuned_pid_robust --plants 20 --seconds 2 4 8

Each line: the episode length [s], the share of episodes whose true speed's peak-to-peak over the last 0.5 s exceeds
5 % of the set value (``hydro_gym.metrics.limit_cycle``, the report's flag), and the median and largest peak-to-peak
over the set value, on ``report.design_eval``'s delayed suite (design seeds, disjoint from the report's plants). A
share that holds as the episodes grow is a sustained cycle, not a slow transient cut off at 2 s.
"""

from __future__ import annotations

import argparse
import dataclasses

import numpy as np

from hydro_gym.benchmark.scoring import run_suite
from hydro_gym.benchmark.suites import build_suites
from hydro_gym.metrics import limit_cycle
from report.design_eval import DESIGN_LOAD_SEED, DESIGN_SEED
from report.registry import load_controller


def main() -> None:
    """Print, for each episode length, the share of limit cycles and the final peak-to-peak speed over |r|."""
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("controller", help="a registered name, a shipped agent set or an agent folder")
    parser.add_argument("--plants", type=int, default=20, help="design plants (default 20)")
    parser.add_argument("--seconds", type=float, nargs="+", default=[2.0, 4.0, 8.0], help="episode lengths [s]")
    a = parser.parse_args()
    sizes = {k: 0 for k in ("heldout", "load", "tracking", "out_of_box", "noisy", "drift", "sine", "real_drive")}
    sc = build_suites({**sizes, "delayed": a.plants}, heldout_seed=DESIGN_SEED, load_seed=DESIGN_LOAD_SEED)["delayed"]
    for seconds in a.seconds:
        long = dataclasses.replace(sc, env_kwargs={**sc.env_kwargs, "episode_seconds": seconds})
        series = run_suite(load_controller(a.controller, 0, long.controller_config), long)
        flags, ptp = [], []
        for x in series:
            m = limit_cycle(x["time"], x["motor_speed"], x["reference"])
            flags.append(m["limit_cycle"])
            ptp.append(m["final_peak_to_peak"] / abs(float(x["reference"][-1])))
        print(f"{seconds:g} s: limit cycles {np.mean(flags):.2f}, peak-to-peak / |r| median {np.median(ptp):.3f}, "
              f"max {np.max(ptp):.3f}", flush=True)  # fmt: skip


if __name__ == "__main__":
    main()
