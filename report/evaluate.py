"""Score trained agents (or PIDs) quickly: the evidence table of agents/README.md.

    python report/evaluate.py agents/pretrained/ppo_seed0/model.zip tuned_pid --plants 40

For each controller: the mean return over ``--episodes`` episodes of the *training* distribution
(env defaults, env seeds from 50 000, unused by training and by the benchmark), and ITAE /
overshoot on the benchmark's nominal, pump_250, bulk_5e9 and heldout_random scenarios
(``--plants`` held-out plants). Prints a markdown table. Returns are computed with the env's
default reward weights whatever the agent was trained with, so rows are comparable.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path
from typing import Any

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
if str(ROOT) not in sys.path:
    sys.path.insert(0, str(ROOT))

EVAL_SEED = 50_000
SCENARIOS = ("nominal", "pump_250", "bulk_5e9", "heldout_random")


def factory(name: str) -> Any:
    """A zero-argument controller factory from a model path or a baseline name."""
    from report import benchmark as B

    if name == "tuned_pid":
        return B.tuned_pid_factory()
    if name == "tuned_pid_robust":
        return B.tuned_pid_factory(robust=True)
    if name == "paper_pid":
        return B.paper_pid_factory()
    from agents.policy import load_controller

    ctrl = load_controller(name)
    return lambda: ctrl


def mean_return(make: Any, episodes: int) -> float:
    """Mean undiscounted return with the env defaults over ``episodes`` seeded episodes."""
    from hydro_gym.envs import make as make_env

    env = make_env("HydroSpeed-v0")
    total = []
    for i in range(episodes):
        ctrl = make()
        ctrl.reset()
        obs, _ = env.reset(seed=EVAL_SEED + i)
        ret, done = 0.0, False
        while not done:
            action, _ = ctrl.predict(obs, deterministic=True)
            obs, r, term, trunc, _ = env.step(action)
            ret += float(r)
            done = term or trunc
        total.append(ret)
    return float(np.mean(total))


def main(argv: list[str] | None = None) -> int:
    from report import benchmark as B

    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("controllers", nargs="+", help="model zips, or tuned_pid / tuned_pid_robust / paper_pid")
    parser.add_argument("--episodes", type=int, default=20, help="training-distribution episodes (default 20)")
    parser.add_argument("--plants", type=int, default=40, help="held-out plants (default 40)")
    a = parser.parse_args(argv)
    scenarios = B.build_scenarios(a.plants)
    head = "| controller | return | " + " | ".join(f"{s} ITAE / OS %" for s in SCENARIOS) + " |"
    print(head)
    print("|---" * (len(SCENARIOS) + 2) + "|")
    for name in a.controllers:
        make = factory(name)
        cells = []
        for s in SCENARIOS:
            ms = [B.score(x, scenarios[s]) for x in B.run_episodes(make, scenarios[s])]
            cells.append(f"{np.mean([m['itae'] for m in ms]):.3g} / {np.mean([m['overshoot_pct'] for m in ms]):.3g}")
        print(f"| {name} | {mean_return(make, a.episodes):.1f} | " + " | ".join(cells) + " |", flush=True)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
