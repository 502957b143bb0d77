"""The swashplate's stick band, seen from a settled loop: how far a one-step voltage pulse moves the speed.

    python -m report.stick_band agents/pretrained/ppo_hist8_seed0 --pump-speed 230 --bulk-modulus 2e9

Runs the controller on one fixed plant (HydroSpeed-v1, no load, no set-value change) for ``--settle`` seconds,
then, from copies of that settled env, applies the controller's last action plus a one-step pulse of each
``--pulses`` height [V] and holds the last action again for ``--after`` seconds. Prints the speed error before
and after each pulse: pulses inside the stick band move nothing, the first ones outside it move the speed by
more than the offsets a policy leaves (agents/PILOT3.md).
"""

from __future__ import annotations

import argparse
import copy
import sys

import numpy as np
import torch

from hydro_gym.envs import HydroSpeedEnv
from hydro_gym.envs.config import version_kwargs
from report.registry import load_controller

__all__ = ["pulse_responses", "main"]


def pulse_responses(
    controller: object,
    pulses: list[float],
    pump_speed: float = 230.0,
    bulk_modulus: float = 2.0e9,
    reference: float = 50.0,
    settle: float = 1.5,
    after: float = 0.4,
    seed: int = 0,
) -> tuple[float, float, list[float]]:
    """``(holding voltage [V], error before [rad/s], error after each pulse [rad/s])``."""
    kw = {**version_kwargs("HydroSpeed-v1"), "pump_speed": pump_speed, "bulk_modulus": bulk_modulus,
          "load_prob": 0.0, "reference_change_prob": 0.0, "moving_start_prob": 0.0}  # fmt: skip
    env = HydroSpeedEnv(**kw)
    obs, _ = env.reset(seed=seed, options={"reference": reference})
    controller.reset()  # type: ignore[attr-defined]
    info: dict = {}
    a = np.zeros((1, 1), np.float32)
    for _ in range(round(settle / env.config.dt)):
        a, _ = controller.predict(obs[None])  # type: ignore[attr-defined]
        obs, _, _, _, info = env.step(a[0])
    hold = float(a[0, 0])
    before = info["reference"] - info["motor_speed"]
    out = []
    for dv in pulses:
        e2 = copy.deepcopy(env)
        seq = [hold + dv / env.config.max_voltage] + [hold] * round(after / env.config.dt)
        for u in seq:
            _, _, _, _, inf = e2.step(np.array([u], np.float32))
        out.append(inf["reference"] - inf["motor_speed"])
    return hold * env.config.max_voltage, before, out


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("controller", help="an agent folder / model zip, or a registered name")
    p.add_argument("--pump-speed", type=float, default=230.0)
    p.add_argument("--bulk-modulus", type=float, default=2.0e9)
    p.add_argument("--reference", type=float, default=50.0)
    p.add_argument("--settle", type=float, default=1.5, help="seconds of the controller before the pulses")
    p.add_argument("--after", type=float, default=0.4, help="seconds held after each pulse")
    p.add_argument("--pulses", type=float, nargs="+", default=[0.5, 1.0, 1.5, 2.0, 4.0, -0.5, -1.0, -1.5, -2.0, -4.0])
    a = p.parse_args(argv)
    for flag, v in (("--settle", a.settle), ("--after", a.after)):
        if not v > 0:
            p.error(f"{flag} must be > 0 seconds, got {v}")
    torch.set_num_threads(1)
    try:
        ctrl = load_controller(a.controller)
    except ValueError as exc:
        print(f"stick_band: error: {exc}", file=sys.stderr)
        return 2
    hold, before, after = pulse_responses(ctrl, a.pulses, a.pump_speed, a.bulk_modulus, a.reference, a.settle, a.after)
    print(f"holding voltage {hold:.3f} V, speed error {before:+.4f} rad/s after {a.settle} s")
    print("| pulse [V], one step | speed error after it [rad/s] |\n|---|---|")
    for dv, e in zip(a.pulses, after, strict=True):
        print(f"| {dv:+.2f} | {e:+.4f} |")
    return 0


if __name__ == "__main__":
    sys.exit(main())
