"""The settled hold (:class:`baselines.lqi.SettledHold`) on design plants: the adaptive LQI's and the cascades'.

The numbers of "The settled hold" in docs/HISTORY.md:

    python docs/hold_scan.py lqi_adaptive --suites delayed noisy real_drive --bands shipped off
    python docs/hold_scan.py lqi_adaptive --suites delayed --bands 0.1 0.3 0.5 --release 1
    python docs/hold_scan.py lqi_adaptive --suites noisy --bands 0.35 1.0
    python docs/hold_scan.py tuned_pid_robust --suites noisy --bands off 0.25 0.5 1.25
    python docs/hold_scan.py tuned_pid_robust --suites noisy real_drive --bands 0.15 0.25 0.35
    python docs/hold_scan.py tuned_pid_robust --suites real_drive --bands off
    python docs/hold_scan.py tuned_pid_fc --suites noisy real_drive --bands off 0.25
    python docs/hold_scan.py tuned_pid_robust tuned_pid_fc --suites delayed --bands off 0.1 1.25

``shipped`` is the controller as the registry builds it (for ``lqi_adaptive`` its own hold: 0.1 rad/s under a found
delay, 0.5 under declared noise; the cascades have none), ``off`` the same without a hold, a number a hold of that
band [rad/s] put on the loop's voltage where the estimator is engaged (on a cascade wrapped around
:meth:`baselines.pid.CascadePID.voltage`, which has no hold of its own); ``--release`` and ``--kick`` the hold's
release bands in bands (:data:`baselines.lqi.HOLD_RELEASE`, :data:`baselines.lqi.HOLD_KICK`). Each line: the
controller, the band, the suite, the share of limit cycles (``hydro_gym.metrics.limit_cycle``, the report's flag)
and the mean ITAE, ``rms_error_settled`` and ``rms_action_change``. The suites are ``report.design_eval``'s design
seeds (disjoint from the report's plants): 100 plants of ``delayed`` and ``noisy``, 50 of ``real_drive``.
"""

from __future__ import annotations

import argparse
from typing import Any

import numpy as np

import baselines.lqi as lqi_module
from baselines.lqi import SettledHold
from hydro_gym.benchmark.scoring import run_suite, score
from hydro_gym.dynamics import State
from hydro_gym.metrics import limit_cycle
from report.design_eval import design_suites
from report.registry import load_controller


def _wrap_cascade(ctrl: Any, hold: SettledHold) -> None:
    """Put ``hold`` on a cascade's voltage where its estimator is engaged (its own voltage() underneath)."""
    voltage, forget = ctrl.voltage, ctrl._forget

    def held_forget(mask: Any) -> None:
        forget(mask)
        hold.reset(mask)

    def held_voltage(signals: Any) -> Any:
        v = voltage(signals)
        est = ctrl.estimator
        x, r = est.x_out, np.broadcast_to(np.asarray(signals["reference"], dtype=np.float64), v.shape)
        return hold(v, r - x[:, State.MOTOR_SPEED], x[:, State.SWASH_SPEED], r, est.engaged)

    ctrl.voltage, ctrl._forget = held_voltage, held_forget


def main() -> None:
    """Print one line per controller, band and suite."""
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("controllers", nargs="+", help="registry names: lqi_adaptive, tuned_pid_robust, ...")
    parser.add_argument("--suites", nargs="+", default=["delayed", "noisy"], help="delayed, noisy, real_drive")
    parser.add_argument("--bands", nargs="+", default=["shipped", "off"], help="'shipped', 'off' or bands [rad/s]")
    parser.add_argument("--release", type=float, default=lqi_module.HOLD_RELEASE, help="release band, in bands")
    parser.add_argument("--kick", type=float, default=lqi_module.HOLD_KICK, help="at-once release, in bands")
    parser.add_argument("--plants", type=int, default=100, help="design plants of delayed and noisy (100)")
    parser.add_argument("--real-plants", type=int, default=50, help="design plants of real_drive (50)")
    a = parser.parse_args()
    lqi_module.HOLD_RELEASE, lqi_module.HOLD_KICK = a.release, a.kick
    sizes = dict.fromkeys(("heldout", "load", "tracking", "out_of_box", "sine", "drift"), 0)
    sizes.update(delayed=a.plants, noisy=a.plants, real_drive=a.real_plants)
    suites = design_suites(sizes)
    for name in a.controllers:
        for band in a.bands:
            for sname in a.suites:
                s = suites[sname]
                ctrl = load_controller(name, 0, s.controller_config)
                own = getattr(ctrl, "hold", None) is not None or name == "lqi_adaptive"
                if band == "off" and own:
                    ctrl.hold = None
                elif band not in ("shipped", "off"):
                    if own:
                        ctrl.hold = SettledHold(float(band))
                    else:
                        _wrap_cascade(ctrl, SettledHold(float(band)))
                series = run_suite(ctrl, s)
                rows = [score(x, s, i) for i, x in enumerate(series)]
                flags = [limit_cycle(x["time"], x["motor_speed"], x["reference"])["limit_cycle"] for x in series]
                cells = " ".join(
                    f"{k} {np.nanmean([r[k] for r in rows]):.4g}"
                    for k in ("itae", "rms_error_settled", "rms_action_change")
                )
                print(f"{name} hold {band}: {sname}: limit cycles {np.mean(flags):.2f} {cells}", flush=True)


if __name__ == "__main__":
    main()
