"""The controllers of Humaidi & Olewi (2009), each named after the figures it produced.

* :class:`OpenLoop`: a constant voltage (Figs 7-8: a 10 V step).
* :class:`PaperInnerLoop`: PI on the swashplate angle (Fig 10; Figs 12-14 with the gain sets of
  :data:`INNER_GAIN_SETS`).
* :class:`PaperCascade`: outer speed PID ``Kp=0.1, KI=1, Kd=0`` around the inner angle loop
  (Fig 11; Figs 15-18).

They are faithful to the paper, not improved: no output limits inside the controller, no
anti-windup, no derivative filter (the env still clips the action to ``+-max_voltage``, and
:func:`hydro_gym.simulate.simulate` clips to its ``max_voltage``, infinite for the paper's
figures). Where the paper is silent we chose, and say so here and in ``docs/PAPER_FIGURES.md``:

* **Units of the angle error: radians.** The listing's state is in radians and the block
  diagrams (Figs 10-11) show no conversion. The degree reading was tried too: it keeps the
  inner loop's reference inside the stop, so the integral could not wind up, against the
  paper's text for Figs 12 and 14.
* **Angle reference of the inner loop alone (Figs 12-14): the step of height 10** that drives
  every other simulation (Fig 7's 10 V step), read as 10 rad. It lies beyond the +-15 deg stop,
  which is exactly why the paper's PI "drives the current without bound" with the plate
  saturated: the angle error stays at ``10 - 0.2618`` rad for good.
* **Angle reference in the cascade: the output of the speed PID, in radians**, fed to the inner
  summer; there is no speed-to-angle feedforward in the paper.
* **Inner gains inside the cascade: Kp=5, KI=0 (Fig 13's set).** The outer loop already has
  the integral action, and Figs 12 and 14 show that an inner integrator winds up at the stops.
* **Speed set value of Figs 15-18: the step of height 10, read as 10 rad/s** (the figures'
  input block is the same step), changeable on the figure script's command line.
"""

from __future__ import annotations

from typing import Any

import numpy as np
import numpy.typing as npt

from baselines.pid import PID, PhysicalController, Signals
from hydro_gym.envs.config import TaskConfig

#: The paper's Fig 9 load profile: (on [s], off [s], torque [N m]) pulses.
FIG9_LOAD = ((2.0, 3.0, 5.0), (6.0, 7.0, -5.0))


def fig9_load(t: float) -> float:
    """The paper's Fig 9 load torque [N m] at time ``t`` [s]: +5 from 2 to 3 s, -5 from 6 to 7 s."""
    for on, off, torque in FIG9_LOAD:
        if on <= t < off:
            return torque
    return 0.0


__all__ = [
    "OpenLoop",
    "PaperInnerLoop",
    "PaperCascade",
    "INNER_GAIN_SETS",
    "CASCADE_SPEED_GAINS",
    "CASCADE_INNER_GAINS",
    "PAPER_STEP",
    "paper_controllers",
    "paper_pid",
]

#: The height of the paper's step input (10 V in Fig 7; also the inner and outer set values here).
PAPER_STEP = 10.0
#: (Kp, KI) of Figs 12, 13, 14; angle error in rad, output in V.
INNER_GAIN_SETS: dict[str, tuple[float, float]] = {
    "fig12": (10.0, 1.0),
    "fig13": (5.0, 0.0),
    "fig14": (5.0, 10.0),
}
#: (Kp, KI, Kd) of the speed PID of Figs 15-18; speed error in rad/s, output the angle reference in rad.
CASCADE_SPEED_GAINS = (0.1, 1.0, 0.0)
#: (Kp, KI) of the inner angle PI used inside the cascade (our choice: Fig 13's set).
CASCADE_INNER_GAINS = INNER_GAIN_SETS["fig13"]


class OpenLoop(PhysicalController):
    """A constant voltage, ignoring every measurement (Figs 7-8).

    Args:
        volts: the applied voltage [V].
        dt: control period [s] (the task's ``dt``).
        max_voltage: the task's voltage scale [V] (the action is ``volts / max_voltage``).
    """

    def __init__(self, volts: float = PAPER_STEP, *, dt: float, max_voltage: float) -> None:
        super().__init__(dt=dt, max_voltage=max_voltage)
        self.volts = float(volts)

    def voltage(self, signals: Signals) -> npt.NDArray[np.float64]:
        """The constant voltage, one per batch element."""
        shape = np.shape(signals["motor_speed"])
        return np.full(shape if shape else (1,), self.volts)


class PaperInnerLoop(PhysicalController):
    """PI on the swashplate angle, ``E = Kp e + KI int e dt`` with ``e = theta_ref - theta`` in rad (Fig 10).

    Args:
        kp: proportional gain [V/rad].
        ki: integral gain [V/(rad s)].
        angle_reference: the inner set value (the paper's step of height 10), in the angle unit.
        dt: control period [s] (the task's ``dt``).
        max_voltage: the task's voltage scale [V] (the action is ``volts / max_voltage``).
        angle_scale: measured angle units per rad (1: radians, the default; 180/pi: the degree
            reading, kept to show it does not change the conclusions).
    """

    def __init__(
        self,
        kp: float,
        ki: float,
        angle_reference: float = PAPER_STEP,
        *,
        dt: float,
        max_voltage: float,
        angle_scale: float = 1.0,
    ) -> None:
        super().__init__(dt=dt, max_voltage=max_voltage)
        self.angle_scale = float(angle_scale)
        self.angle_reference = float(angle_reference)
        self.pi = PID(kp, ki, 0.0, dt=dt, anti_windup="none")

    def _memory_rows(self) -> int:
        return int(np.size(self.pi.integral))

    def _forget(self, mask: npt.NDArray[np.bool_] | None) -> None:
        """Zero the integrator (of the rows in ``mask``; None: all)."""
        self.pi.reset(mask)

    def voltage(self, signals: Signals) -> npt.NDArray[np.float64]:
        """PI of the angle error; the paper's integrator runs free."""
        theta = self.angle_scale * np.asarray(signals["swash_angle"], dtype=np.float64)
        return self.pi.update(self.angle_reference - theta)


class PaperCascade(PhysicalController):
    """Speed PID (``Kp=0.1, KI=1, Kd=0``) whose output is the angle reference of the inner PI (Fig 11).

    ``theta_ref = Kp_w e_w + KI_w int e_w dt + Kd_w de_w/dt`` [rad] with ``e_w = r - w_m`` [rad/s],
    then ``E = Kp_t e_t + KI_t int e_t dt`` [V] with ``e_t = theta_ref - theta`` [rad]. The
    derivative (zero in the paper) is on the error and unfiltered, as in a textbook PID block.

    Args:
        speed_gains: (Kp, KI, Kd) of the speed PID.
        inner_gains: (Kp, KI) of the angle PI.
        dt: control period [s] (the task's ``dt``).
        max_voltage: the task's voltage scale [V] (the action is ``volts / max_voltage``).
        angle_scale: angle units per rad of the angle reference and error (1: radians).
    """

    def __init__(
        self,
        speed_gains: tuple[float, float, float] = CASCADE_SPEED_GAINS,
        inner_gains: tuple[float, float] = CASCADE_INNER_GAINS,
        *,
        dt: float,
        max_voltage: float,
        angle_scale: float = 1.0,
    ) -> None:
        super().__init__(dt=dt, max_voltage=max_voltage)
        self.angle_scale = float(angle_scale)
        self.speed_gains = tuple(float(g) for g in speed_gains)
        self.inner_gains = tuple(float(g) for g in inner_gains)
        self.speed_pid = PID(*self.speed_gains, dt=dt, anti_windup="none")
        self.angle_pi = PID(self.inner_gains[0], self.inner_gains[1], 0.0, dt=dt, anti_windup="none")

    def _memory_rows(self) -> int:
        return int(np.size(self.speed_pid.integral))

    def _forget(self, mask: npt.NDArray[np.bool_] | None) -> None:
        """Zero both integrators (of the rows in ``mask``; None: all)."""
        self.speed_pid.reset(mask)
        self.angle_pi.reset(mask)

    def voltage(self, signals: Signals) -> npt.NDArray[np.float64]:
        """Speed PID -> angle reference [rad] -> angle PI -> voltage [V]."""
        e_w = np.asarray(signals["reference"], dtype=np.float64) - np.asarray(signals["motor_speed"], dtype=np.float64)
        theta_ref = self.speed_pid.update(e_w)
        theta = self.angle_scale * np.asarray(signals["swash_angle"], dtype=np.float64)
        return self.angle_pi.update(theta_ref - theta)


def paper_controllers(dt: float, max_voltage: float) -> dict[str, Any]:
    """Fresh instances of every named paper controller at period ``dt`` [s] and voltage scale ``max_voltage`` [V]."""
    out: dict[str, Any] = {"open_loop_10V": OpenLoop(PAPER_STEP, dt=dt, max_voltage=max_voltage)}
    for fig, (kp, ki) in INNER_GAIN_SETS.items():
        name = f"inner_pi_kp{kp:g}_ki{ki:g}_{fig}"
        out[name] = PaperInnerLoop(kp, ki, dt=dt, max_voltage=max_voltage)
    out["paper_cascade"] = PaperCascade(dt=dt, max_voltage=max_voltage)
    return out


def paper_pid(cfg: TaskConfig, seed: int = 0) -> PaperCascade:
    """The report's ``paper_pid`` row: the paper's cascade at ``cfg``'s period and voltage scale (``seed`` unused)."""
    return PaperCascade(dt=cfg.dt, max_voltage=cfg.max_voltage)
