"""The plant kernel's numerical kick at the swashplate's stick band (docs/MODEL.md, "A numerical kick").

A swashplate settled on the edge of its stick band (the drive torque at breakaway, where a loop with integral action
leaves it) creeps at a tiny speed. Lowering the voltage into the band should stop it where it is (Karnopp: the
torque falls below breakaway, the speed reaches zero and sticks). With the tasks' integration (4 RK4 sub-steps of a
5 ms step, Karnopp window 1e-6 rad/s), an RK4 stage overshoots zero speed, the Coulomb term flips sign inside the
sub-step, and the stage after it is kicked by ``(T + T_c) / J`` (about 290 rad/s^2): the plate moves on by up to
9 mrad and the motor speed by up to 4 rad/s. With 40 sub-steps the move is 0.02-0.35 mrad, with 400 none, and with a
window of 0.01 rad/s none at 4 sub-steps: the move is the integration's, not the model's.

    python docs/karnopp_kick.py

prints, per window and sub-step count, the plate's move and the motor speed's change over 0.2 s at two voltages
inside the stick band, from a state of a ``delayed`` design episode's adaptive LQI settled at 40 rad/s (pump 210.7
rad/s, bulk modulus 3.51 GPa; voltage -0.958 V, the band's edge; its centre is -1.724 V).

    python docs/karnopp_kick.py --loops tuned_pid_robust tuned_pid_fc lqi_adaptive --windows 1e-6 0.01
    python docs/karnopp_kick.py --loops mpc_adaptive --windows 1e-6 0.01 --plants 20

runs the named registry controllers on ``report.design_eval``'s design suites (``--suites``: ``ideal``, the
``delayed`` episodes without their delays, ``delayed`` and ``noisy``; ``--plants`` each) with the plant's Karnopp
window replaced, the controllers built for the same plant, and prints the share of limit cycles and the mean ITAE:
how much of the loops' hunting at the stick band is the integration's.
"""

from __future__ import annotations

import argparse
import dataclasses

import numpy as np

from hydro_gym.conditions import Conditions
from hydro_gym.dynamics import coefficients, integrate_inplace
from hydro_gym.params import PlantParams

#: current [A], plate speed [rad/s], angle [rad], pressure [Pa], motor speed [rad/s]
SETTLED = np.array([[-0.1984, 0.0, 0.0851841, 16.400e5, 40.074]])
DT = 0.005


def kick() -> None:
    """Print one line per window, sub-step count and voltage."""
    plant = dataclasses.replace(PlantParams(), pump_speed_rad_s=210.70688523904826, bulk_modulus_pa=3512009161.124578)
    for window in (1e-6, 0.01):
        row = coefficients(dataclasses.replace(plant, stick_window_rad_s=window))[None, :]
        for substeps in (4, 40, 400):
            for volts in (-1.2, -1.724):
                x = SETTLED.copy()
                for _ in range(40):
                    integrate_inplace(x, np.array([[volts, 0.0]]), row, DT, substeps)
                moved = (x[0, 2] - SETTLED[0, 2]) * 1e3
                print(
                    f"window {window:g} rad/s, {substeps} sub-steps, {volts} V: plate moved {moved:.4f} mrad, "
                    f"motor speed changed {x[0, 4] - SETTLED[0, 4]:+.3f} rad/s"
                )


def loops(names: list[str], windows: list[float], suites: list[str], plants: int) -> None:
    """Print one line per controller, window and suite: limit-cycle share and mean ITAE."""
    from hydro_gym.benchmark.scoring import run_suite, score
    from hydro_gym.metrics import limit_cycle
    from report.design_eval import design_suites
    from report.registry import load_controller

    sizes = dict.fromkeys(("heldout", "load", "tracking", "out_of_box", "sine", "drift", "real_drive"), 0)
    base = design_suites({**sizes, "delayed": plants, "noisy": plants})
    delayed = base["delayed"]
    base["ideal"] = dataclasses.replace(delayed, env_kwargs={**delayed.env_kwargs, "conditions": Conditions()})
    for window in windows:
        params = dataclasses.replace(PlantParams(), stick_window_rad_s=window)
        for sname in suites:
            s = dataclasses.replace(base[sname], env_kwargs={**base[sname].env_kwargs, "params": params})
            for name in names:
                try:
                    ctrl = load_controller(name, 0, s.controller_config)
                except np.linalg.LinAlgError as exc:  # the LQI's linearisation at rest sees the plate stuck
                    print(f"window {window:g} rad/s: {sname}: {name}: not built ({exc})", flush=True)
                    continue
                series = run_suite(ctrl, s)
                itae = np.mean([score(x, s, i)["itae"] for i, x in enumerate(series)])
                lc = np.mean([limit_cycle(x["time"], x["motor_speed"], x["reference"])["limit_cycle"] for x in series])
                print(f"window {window:g} rad/s: {sname}: {name}: limit cycles {lc:.2f} itae {itae:.4g}", flush=True)


def main() -> None:
    """The kick (no ``--loops``) or the loops on the design suites."""
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--loops", nargs="*", default=None, help="registry controllers to run on design suites")
    parser.add_argument("--windows", type=float, nargs="+", default=[1e-6, 0.01], help="Karnopp windows [rad/s]")
    parser.add_argument("--suites", nargs="+", default=["ideal", "delayed", "noisy"])
    parser.add_argument("--plants", type=int, default=100, help="design plants per suite (100)")
    a = parser.parse_args()
    if a.loops:
        loops(a.loops, a.windows, a.suites, a.plants)
    else:
        kick()


if __name__ == "__main__":
    main()
