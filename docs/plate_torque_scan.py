"""How much a controller depends on the plate's torque balance: the nominal step at several barrel torques S1.

The numbers of docs/HISTORY.md, "Moving set values and a drawn barrel torque":

    python docs/plate_torque_scan.py tuned_pid_robust ppo                 # shipped rows (ppo: seed 0)
    python docs/plate_torque_scan.py runs/f_seed0 --s1 0.096 0.5 1.0 2.6  # an agent folder

Each line: the controller, then for each ``S1`` [N m] (``PlantParams.barrel_torque_s1_nm``, eqs 9-10; the listing's
value 0.096 first) the ITAE of the benchmark's ``nominal`` suite on the equations' model with that ``S1``, and last the
ITAE of the ``listing_nominal`` suite (the paper's Appendix II model, whose plate carries the motor's 2.14 N m Coulomb
torque besides its own while the motor turns). Both suites are single nominal episodes, not held-out plants.
"""

from __future__ import annotations

import argparse
import dataclasses

from hydro_gym import PlantParams
from hydro_gym.benchmark.scoring import run_suite, score
from hydro_gym.benchmark.suites import build_suites
from report.registry import load_controller


def main() -> None:
    """Print a table of each controller's nominal ITAE at each barrel torque S1, and on the listing's model."""
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("controllers", nargs="+", help="registered names, shipped agent sets or agent folders")
    parser.add_argument("--s1", type=float, nargs="+", default=[0.096, 0.5, 1.0, 2.6], help="barrel torques [N m]")
    parser.add_argument("--seed", type=int, default=0, help="the agent set's seed (default 0)")
    a = parser.parse_args()
    suites = build_suites({k: 0 for k in ("heldout", "load", "tracking", "out_of_box", "noisy", "delayed", "drift",
                                           "sine", "real_drive")})  # fmt: skip
    nominal, listing = suites["nominal"], suites["listing_nominal"]
    print("| controller | " + " | ".join(f"S1 {s:g}" for s in a.s1) + " | listing |")
    print("|---" * (len(a.s1) + 2) + "|")
    for name in a.controllers:
        cells = []
        for s1 in [*a.s1, None]:
            if s1 is None:
                sc = listing
            else:
                params = dataclasses.replace(PlantParams(), barrel_torque_s1_nm=s1)
                sc = dataclasses.replace(nominal, env_kwargs={**nominal.env_kwargs, "params": params})
            series = run_suite(load_controller(name, a.seed, sc.controller_config), sc)
            cells.append(f"{score(series[0], sc, 0)['itae']:.3g}")
        print(f"| {name} | " + " | ".join(cells) + " |", flush=True)


if __name__ == "__main__":
    main()
