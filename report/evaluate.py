"""Score trained agents (or any controller) quickly: the evidence table of agents/README.md.

    python -m report.evaluate agents/pretrained/ppo_seed0 tuned_pid --plants 40

For each controller (any name or path :func:`report.load_controller` takes): the mean return over
``--episodes`` episodes of the *training* distribution (env defaults, env seeds from 50 000, unused
by training and by the report), and ITAE / overshoot on the report's nominal, pump_250, bulk_5e9
and heldout_random scenarios (``--plants`` held-out plants). Prints a markdown table. Returns are
computed with the env's default reward weights whatever the agent was trained with, so rows are
comparable. Every episode runs through :func:`hydro_gym.controllers.rollout` on a vector env.
"""

from __future__ import annotations

import argparse
import sys
from typing import Any

import numpy as np
import torch

from hydro_gym.controllers import rollout
from hydro_gym.envs import HydroSpeedVectorEnv
from report.registry import load_controller
from report.run import run_scenario, score
from report.scenarios import build_scenarios

EVAL_SEED = 50_000
SCENARIOS = ("nominal", "pump_250", "bulk_5e9", "heldout_random")


def mean_return(controller: Any, episodes: int) -> float:
    """Mean undiscounted return with the env defaults over ``episodes`` episodes seeded ``EVAL_SEED + i``."""
    env = HydroSpeedVectorEnv(num_envs=episodes)
    series = rollout(env, controller, seed=[EVAL_SEED + i for i in range(episodes)])
    return float(np.mean([np.sum(s["reward"]) for s in series]))


def main(argv: list[str] | None = None) -> int:
    """Print the table; exit code 2 with a one-line error for a controller that cannot be loaded."""
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("controllers", nargs="+", help="agent folders / model zips, or registered names")
    parser.add_argument("--episodes", type=int, default=20, help="training-distribution episodes (default 20)")
    parser.add_argument("--plants", type=int, default=40, help="held-out plants (default 40)")
    a = parser.parse_args(argv)
    torch.set_num_threads(1)  # small batches: one thread is fastest (see report.run.run)
    scenarios = build_scenarios(a.plants, 0)
    head = "| controller | return | " + " | ".join(f"{s} ITAE / OS %" for s in SCENARIOS) + " |"
    print(head)
    print("|---" * (len(SCENARIOS) + 2) + "|")
    for name in a.controllers:
        try:
            ctrl = load_controller(name)
        except ValueError as exc:
            print(f"evaluate: error: {exc}", file=sys.stderr)
            return 2
        cells = []
        for s in SCENARIOS:
            sc = scenarios[s]
            ms = [score(x, sc, i) for i, x in enumerate(run_scenario(ctrl, sc))]
            cells.append(f"{np.mean([m['itae'] for m in ms]):.3g} / {np.mean([m['overshoot_pct'] for m in ms]):.3g}")
        print(f"| {name} | {mean_return(ctrl, a.episodes):.1f} | " + " | ".join(cells) + " |", flush=True)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
