"""Where a pure policy's held-out ITAE goes: its swashplate stuck inside the stick band, off the set value.

The numbers of "PPO: a stuck swashplate, a clock and a colder exploration" in docs/HISTORY.md:

    python docs/ppo_stick_probe.py agents/pretrained/ppo_seed0 agents/pretrained/ppo_seed1 agents/pretrained/ppo_seed2

For each agent folder, on ``report.design_eval``'s held-out design plants (noise-free sensors, disjoint from the
report's plants), over the last 0.5 s of each episode: the share of episodes whose swashplate does not move at all
(peak-to-peak angle 0), the largest peak-to-peak voltage [V] among those, and the mean absolute speed error [rad/s];
then ITAE, ``steady_state_error`` and ``rms_action_change`` of the policy deterministic (as the report runs it) and
sampled from its Gaussian (the exploration std it ended training with; torch seeded per agent), which is a dither
of that std on the voltage.
"""

from __future__ import annotations

import argparse

import numpy as np
import torch

from agents.policy import load_agent
from hydro_gym.benchmark.scoring import run_suite, score
from report.design_eval import design_suites

TAIL = 100  # steps: the last 0.5 s at 5 ms


def main() -> None:
    """Print the probe's lines for each agent folder given."""
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("agents", nargs="+", help="agent folders (agents/pretrained/NAME or a train.py --out)")
    ap.add_argument("--plants", type=int, default=40, help="held-out design plants (default 40)")
    args = ap.parse_args()
    if args.plants < 1:
        ap.error(f"--plants must be >= 1, got {args.plants}")
    suite = design_suites({"heldout": args.plants})["heldout"]
    for path in args.agents:
        for sampled in (False, True):
            torch.manual_seed(0)
            ctrl = load_agent(path)
            if sampled:
                act = ctrl.act
                ctrl.act = lambda obs, deterministic=True, _act=act: _act(obs, deterministic=False)
            series = run_suite(ctrl, suite)
            rows = [score(x, suite, i) for i, x in enumerate(series)]
            mean = {
                k: float(np.nanmean([r[k] for r in rows])) for k in ("itae", "steady_state_error", "rms_action_change")
            }
            line = f"{path} {'sampled' if sampled else 'deterministic'}: " + " ".join(
                f"{k} {v:.4g}" for k, v in mean.items()
            )
            if not sampled:
                stuck = [np.ptp(np.asarray(x["swash_angle"])[-TAIL:]) == 0.0 for x in series]
                volts = [np.ptp(np.asarray(x["voltage"])[-TAIL:]) for x, s in zip(series, stuck, strict=True) if s]
                err = [
                    np.mean(np.abs(np.asarray(x["reference"])[-TAIL:] - np.asarray(x["motor_speed"])[-TAIL:]))
                    for x in series
                ]
                line += f" | plate stuck over the last 0.5 s: {np.mean(stuck):.2f}"
                vmax = max(volts, default=0.0)
                line += f" (voltage peak-to-peak at most {vmax:.3f} V), mean |error| {np.mean(err):.3f} rad/s"
            print(line, flush=True)


if __name__ == "__main__":
    main()
