"""A cascade PID's gains file at several speed dead bands, on design plants (docs/HISTORY.md's robust PID).

The numbers of "The robust PID's hunting" in docs/HISTORY.md:

    python docs/pid_deadband_scan.py baselines/tuned_gains_robust.json --deadbands 1.25 0
    git show 8da6325:baselines/tuned_gains_robust.json > /tmp/old.json
    python docs/pid_deadband_scan.py /tmp/old.json --deadbands 0 1 1.25

Each line: the dead band [rad/s], the suite, the share of episodes whose true speed's peak-to-peak over the last
0.5 s exceeds 5 % of the set value (``hydro_gym.metrics.limit_cycle``, the report's flag), and the mean ITAE,
overshoot, steady-state error and (load) pulses recovered. The suites are ``report.design_eval``'s design seeds
(disjoint from the report's plants): ``ideal`` is the ``delayed`` suite's episodes without its delays, ``delayed``
the same with the untold two steps, ``load`` the load pulses, ``noisy`` the real drive's sensors (there the
estimator's own dead band, 1 rad/s, is the floor: the larger of the two acts), and ``out_of_box``, ``tracking`` and
``sine`` on their own design seeds (``--suites ... out_of_box tracking sine``). The cascade is built as the registry
builds it (:meth:`baselines.pid.CascadePID.for_env`: its estimator, the file's friction compensation).
"""

from __future__ import annotations

import argparse
import dataclasses
import json

import numpy as np

from baselines.pid import CascadeGains, CascadePID
from hydro_gym.benchmark.scoring import run_suite, score
from hydro_gym.conditions import Conditions
from hydro_gym.metrics import limit_cycle
from report.design_eval import design_suites


def main() -> None:
    """Print one line per dead band and suite."""
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("gains", help="a gains file of baselines.tune (its 'gains' and 'friction_compensation')")
    parser.add_argument("--deadbands", type=float, nargs="+", default=[0.0, 1.25], help="dead bands [rad/s]")
    parser.add_argument("--plants", type=int, default=100, help="design plants of ideal, delayed, noisy (100)")
    parser.add_argument("--load-plants", type=int, default=50, help="design plants of load (50)")
    parser.add_argument("--moving-plants", type=int, default=50, help="design plants of out_of_box, tracking, sine")
    parser.add_argument("--suites", nargs="+", default=["ideal", "delayed", "load", "noisy"])
    a = parser.parse_args()
    record = json.loads(open(a.gains).read())
    gains = CascadeGains.from_dict(record["gains"])
    fc = float(record.get("friction_compensation", 0.0))
    sizes = dict.fromkeys(("heldout", "drift", "real_drive"), 0)
    sizes.update(delayed=a.plants, noisy=a.plants, load=a.load_plants)
    sizes.update(dict.fromkeys(("tracking", "out_of_box", "sine"), a.moving_plants))
    suites = design_suites(sizes)
    delayed = suites["delayed"]
    suites["ideal"] = dataclasses.replace(delayed, env_kwargs={**delayed.env_kwargs, "conditions": Conditions()})
    for db in a.deadbands:
        for name in a.suites:
            s = suites[name]
            ctrl = CascadePID.for_env(s.controller_config, gains, friction_compensation=fc, speed_deadband=db)
            series = run_suite(ctrl, s)
            rows = [score(x, s, i) for i, x in enumerate(series)]
            flags = [limit_cycle(x["time"], x["motor_speed"], x["reference"])["limit_cycle"] for x in series]
            keys = [k for k in ("itae", "overshoot_pct", "steady_state_error", "recovered") if k in rows[0]]
            cells = " ".join(f"{k} {np.nanmean([r[k] for r in rows]):.3g}" for k in keys)
            print(f"dead band {db:g}: {name}: limit cycles {np.mean(flags):.2f} {cells}", flush=True)


if __name__ == "__main__":
    main()
