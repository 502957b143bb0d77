"""PID in physical units, written once and vectorised over a batch, and the cascade built from it.

* :class:`PID`: discrete PID with output limits, anti-windup (back-calculation or conditional
  integration), derivative on the measurement with a first-order filter, and an optional
  feedforward added before the saturation. Every gain may be a scalar or one value per batch
  element, so the same code runs one controller inside ``predict`` and a population of
  candidates inside the tuner (:mod:`baselines.tune`).
* :class:`PhysicalController`: the boundary between physical units and the env. A subclass
  computes a voltage from SI signals in :meth:`~PhysicalController.voltage`; the protocol's base
  (:class:`hydro_gym.controllers.BatchController`) decodes the observation with
  :func:`hydro_gym.envs.spec.decode` (so the PID sees exactly what an agent sees) and maps volts to
  the normalised action ``volts / max_voltage``.
* :class:`CascadePID`: speed loop around a swashplate-angle loop, with the static feedforwards
  a control engineer derives from the steady state (documented on the class).

A physical controller runs without the env in :func:`hydro_gym.simulate.simulate` (the paper's
scenarios, the tuner); its feedforwards come from :mod:`hydro_gym.equilibrium`.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np
import numpy.typing as npt

from baselines.estimator import PROCESS_STD, SLOW_IDENTIFIER, SPEED_DEADBAND, StateEstimator, deadband
from baselines.identifier import KernelIdentifier
from hydro_gym.controllers import BatchController
from hydro_gym.dynamics import coefficients
from hydro_gym.envs.config import TaskConfig
from hydro_gym.envs.spec import STATE_SIGNALS, observed_state
from hydro_gym.equilibrium import angle_feedforward, holding_voltage
from hydro_gym.params import PlantParams

__all__ = [
    "PID",
    "PhysicalController",
    "CascadeGains",
    "CascadePID",
    "SetValuePrefilter",
    "REFERENCE_JUMP_RATE",
    "STUCK_PLATE_SPEED",
    "cascade_estimator",
    "tuned_options",
]

FloatArray = npt.NDArray[np.float64]
Signals = Mapping[str, Any]

ANTI_WINDUP = ("back_calculation", "conditional", "none")


class PID:
    """Discrete PID controller, vectorised over a leading batch axis.

    At each sample ``k`` (period ``dt``)::

        D_k = a D_{k-1} + (1 - a) d_k,        a = tf / (tf + dt)      (first-order derivative filter)
        u_k = ff_k + kp e_k + I_k + kd D_k
        v_k = clip(u_k, u_min, u_max)                                  (output limits)
        I_{k+1} = I_k + ki e_k dt + min(dt / tt, 1) (v_k - u_k)         (back-calculation)

    where ``d_k`` is ``-dy/dt`` (derivative on the measurement, so a set-value step does not
    kick the output) from a measured rate, from a finite difference of the measurement, or, with
    neither, the finite difference of the error. With ``anti_windup="conditional"`` the
    integrator is frozen while the output is saturated and the error pushes it further into
    saturation; with ``"none"`` it integrates freely (the paper's controllers). The integrator
    ``I`` is kept in output units, so a change of ``ki`` does not bump the output.

    Args:
        kp: proportional gain [output units / error units].
        ki: integral gain [output units / (error units s)].
        kd: derivative gain [output units s / error units].
        dt: sample period [s].
        tf: derivative filter time constant [s] (0: no filter).
        u_min: lower output limit.
        u_max: upper output limit.
        anti_windup: ``"back_calculation"``, ``"conditional"`` or ``"none"``.
        tt: back-calculation tracking time constant [s]; default Astrom-Hagglund's
            ``sqrt(Ti Td)`` (``Ti = kp/ki``, ``Td = kd/kp``), or ``Ti`` for a PI.
        batch: batch size of the internal state; default the broadcast size of the gains.
    """

    def __init__(
        self,
        kp: npt.ArrayLike,
        ki: npt.ArrayLike = 0.0,
        kd: npt.ArrayLike = 0.0,
        *,
        dt: float,
        tf: npt.ArrayLike = 0.0,
        u_min: npt.ArrayLike = -math.inf,
        u_max: npt.ArrayLike = math.inf,
        anti_windup: str = "back_calculation",
        tt: npt.ArrayLike | None = None,
        batch: int | None = None,
    ) -> None:
        if not (math.isfinite(dt) and dt > 0.0):
            raise ValueError(f"dt must be positive and finite, got {dt!r}")
        if anti_windup not in ANTI_WINDUP:
            raise ValueError(f"anti_windup must be one of {ANTI_WINDUP}, got {anti_windup!r}")
        arrays = np.broadcast_arrays(*(np.atleast_1d(np.asarray(v, dtype=np.float64)) for v in (kp, ki, kd, tf)))
        self.kp, self.ki, self.kd, self.tf = (np.array(a) for a in arrays)
        if np.any(self.tf < 0.0):
            raise ValueError("tf must be non-negative")
        self.u_min = np.asarray(u_min, dtype=np.float64)
        self.u_max = np.asarray(u_max, dtype=np.float64)
        if np.any(self.u_min > self.u_max):
            raise ValueError("u_min must not exceed u_max")
        self.dt = float(dt)
        self.anti_windup = anti_windup
        if tt is None:
            with np.errstate(divide="ignore", invalid="ignore"):
                ti = np.where(self.ki > 0.0, self.kp / self.ki, np.inf)
                td = np.where(self.kp > 0.0, self.kd / self.kp, 0.0)
                tt_arr = np.where(td > 0.0, np.sqrt(ti * td), ti)
            tt_arr = np.where(np.isfinite(tt_arr) & (tt_arr > 0.0), tt_arr, self.dt)
        else:
            tt_arr = np.broadcast_to(np.asarray(tt, dtype=np.float64), self.kp.shape)
        self.tracking = np.minimum(self.dt / tt_arr, 1.0)
        self.filter_pole = self.tf / (self.tf + self.dt)
        self.batch = int(batch) if batch is not None else int(self.kp.shape[0])
        self.reset()

    def reset(self, mask: npt.ArrayLike | None = None) -> None:
        """Zero the integrator and the derivative filter (of the batch elements where ``mask`` is true)."""
        if mask is None:
            self.integral = np.zeros(self.batch)
            self.derivative = np.zeros(self.batch)
            self._previous = np.full(self.batch, np.nan)
            return
        m = np.asarray(mask, dtype=bool)
        for name in ("integral", "derivative"):
            arr = np.array(np.broadcast_to(getattr(self, name), m.shape), dtype=np.float64)
            arr[m] = 0.0
            setattr(self, name, arr)
        prev = np.array(np.broadcast_to(self._previous, m.shape), dtype=np.float64)
        prev[m] = np.nan
        self._previous = prev

    def update(
        self,
        error: npt.ArrayLike,
        measurement: npt.ArrayLike | None = None,
        rate: npt.ArrayLike | None = None,
        feedforward: npt.ArrayLike = 0.0,
    ) -> FloatArray:
        """One sample: the saturated output for ``error``; advances the integrator and the filter.

        Args:
            error: set value minus measurement.
            measurement: the measured output (for the derivative on the measurement).
            rate: the measured time derivative of ``measurement``, used instead of a finite
                difference when the sensor provides it (the swashplate speed is the angle's rate).
            feedforward: added to the output before the saturation.

        Returns:
            The output, clipped to ``[u_min, u_max]``, with the batch shape.
        """
        e = np.asarray(error, dtype=np.float64)
        if rate is not None:
            d_raw = -np.asarray(rate, dtype=np.float64)
            sample = e
        else:
            sample = e if measurement is None else np.asarray(measurement, dtype=np.float64)
            prev = np.where(np.isnan(self._previous), sample, self._previous)
            diff = (sample - prev) / self.dt
            d_raw = diff if measurement is None else -diff
        self._previous = np.array(np.broadcast_to(sample, np.broadcast_shapes(np.shape(sample), (self.batch,))))
        self.derivative = self.filter_pole * self.derivative + (1.0 - self.filter_pole) * d_raw
        u = np.asarray(feedforward, dtype=np.float64) + self.kp * e + self.integral + self.kd * self.derivative
        v = np.clip(u, self.u_min, self.u_max)
        step = self.ki * e * self.dt
        if self.anti_windup == "back_calculation":
            self.integral = self.integral + step + self.tracking * (v - u)
        elif self.anti_windup == "conditional":
            pushing = ((u > self.u_max) & (step > 0.0)) | ((u < self.u_min) & (step < 0.0))
            self.integral = self.integral + np.where(pushing, 0.0, step)
        else:
            self.integral = self.integral + step
        return v


#: The swashplate speed [rad/s] below which a controller takes the plate as stuck (the cascade's friction
#: compensation acts there, :class:`baselines.lqi.SettledHold` holds there).
STUCK_PLATE_SPEED = 1.0e-3
#: A set value that moves faster than this [rad/s^2] is a step to be shaped by the prefilter, slower it is a
#: trajectory to be followed as it is: 5 rad/s in a 5 ms step, where the suites' sines change by at most 0.5 and
#: their steps by 20 or more.
REFERENCE_JUMP_RATE = 1000.0


class SetValuePrefilter:
    """The set-value prefilter of a two-degree-of-freedom loop: a first-order lag on the set value's jumps only.

    ``r_f = r + o`` with the offset ``o_k = a (o_{k-1} - j_k)``, ``a = exp(-dt / tau)`` (``gain = 1 - a``), where
    ``j_k = r_k - r_{k-1}`` if it exceeds ``jump`` in magnitude (else 0), and ``o_0 = a (y_0 - r_0)``: the filter
    starts at the measured output ``y_0``. On a step (and from the start) this is the lag ``r_f = r_f' + gain
    (r - r_f')``, so a step does not slam the plant and ring it; a set value that moves by less than ``jump`` per
    step (a ramp, a sine) passes unfiltered, where a lag on the whole set value would trail it by ``tau`` times its
    rate (``jump`` 0: every change is a jump, the plain lag; inf: none, no prefilter after the start).
    """

    def __init__(self, gain: npt.ArrayLike, jump: float) -> None:
        self.decay = 1.0 - np.asarray(gain, dtype=np.float64)
        if not (jump >= 0.0):
            raise ValueError(f"jump must be >= 0, got {jump!r}")
        self.jump = float(jump)
        self.reset()

    def reset(self, mask: npt.ArrayLike | None = None) -> None:
        """Forget the set value (of the batch elements where ``mask`` is true): the next call starts at ``y``."""
        if mask is None:
            self._raw: Any = np.nan
            self._offset: Any = 0.0
            return
        m = np.asarray(mask, dtype=bool)
        raw = np.array(np.broadcast_to(self._raw, m.shape), dtype=np.float64)
        raw[m] = np.nan
        self._raw = raw
        self._offset = np.array(np.broadcast_to(self._offset, m.shape), dtype=np.float64)

    def __call__(self, reference: npt.ArrayLike, measured: npt.ArrayLike) -> FloatArray:
        """The filtered set value for this step's set value and measured output."""
        r = np.asarray(reference, dtype=np.float64)
        y = np.asarray(measured, dtype=np.float64)
        prev = np.broadcast_to(self._raw, r.shape)
        fresh = np.isnan(prev)
        step = np.where(fresh, 0.0, r - prev)
        jump = np.where(np.abs(step) > self.jump, step, 0.0)
        offset = self.decay * np.where(fresh, y - r, self._offset - jump)
        self._raw, self._offset = r.copy(), offset
        return r + offset


class PhysicalController(BatchController):
    """Base class of the PID baselines: physical units inside, the env's normalised action outside.

    Subclasses implement :meth:`voltage` on SI signals (keys of :func:`hydro_gym.envs.spec.decode`:
    ``reference``, ``motor_speed``, ``swash_angle``, ``swash_speed``, ``pressure``, ``current``,
    ...) and their memory (:meth:`_forget`); :class:`hydro_gym.controllers.BatchController` owns
    ``predict`` and ``reset``, so a benchmark loop cannot tell a PID from a trained agent. The same
    :meth:`voltage` runs without the env in :func:`hydro_gym.simulate.simulate`.

    Args:
        dt: the control period the controller is built for [s] (the task's ``dt``).
        max_voltage: the task's voltage scale [V]: ``action = volts / max_voltage``.
    """

    def __init__(self, *, dt: float, max_voltage: float) -> None:
        if not (math.isfinite(dt) and dt > 0.0):
            raise ValueError(f"dt must be positive and finite, got {dt!r}")
        if not max_voltage > 0.0:
            raise ValueError(f"max_voltage must be positive, got {max_voltage!r}")
        self.dt = float(dt)
        self.max_voltage = float(max_voltage)

    def _memory_rows(self) -> int:
        """How many rows the memory holds (1: fresh, it broadcasts over any batch)."""
        return 1

    def _resize(self, n: int) -> None:
        # a fresh memory broadcasts over any batch, and one already of n rows (built by voltage() calls, as
        # simulate makes them) is kept; only a memory of another batch starts over
        if self._memory_rows() not in (1, n):
            self._forget(None)


@dataclass(frozen=True)
class CascadeGains:
    """Gains of :class:`CascadePID`; each a float, or an array with one value per candidate.

    Attributes:
        speed_kp: speed-loop proportional gain [rad of angle reference per rad/s of speed error].
        speed_ki: speed-loop integral gain [rad / (rad/s s)].
        speed_kd: speed-loop derivative gain [rad s / (rad/s)], on the measured motor speed.
        angle_kp: angle-loop proportional gain [V/rad].
        angle_ki: angle-loop integral gain [V/(rad s)].
        angle_kd: angle-loop derivative gain [V s/rad], on the measured swashplate speed.
        speed_tf: speed-loop derivative filter time constant [s].
        angle_tf: angle-loop derivative filter time constant [s].
        reference_tf: time constant [s] of the first-order set-value prefilter (0: none).
    """

    speed_kp: Any = 0.005
    speed_ki: Any = 0.05
    speed_kd: Any = 0.0
    angle_kp: Any = 200.0
    angle_ki: Any = 500.0
    angle_kd: Any = 2.0
    speed_tf: Any = 0.01
    angle_tf: Any = 0.005
    reference_tf: Any = 0.0

    def to_dict(self) -> dict[str, float]:
        """Plain floats, for JSON."""
        return {f.name: float(np.asarray(getattr(self, f.name)).reshape(-1)[0]) for f in dataclasses.fields(self)}

    def to_arrays(self) -> dict[str, FloatArray]:
        """Every gain as a 1-D float array (length 1 for a scalar)."""
        return {
            f.name: np.atleast_1d(np.asarray(getattr(self, f.name), dtype=np.float64)) for f in dataclasses.fields(self)
        }

    @classmethod
    def from_dict(cls, d: Mapping[str, Any]) -> CascadeGains:
        """Gains from a dict with (a subset of) the field names; unknown keys are ignored."""
        names = {f.name for f in dataclasses.fields(cls)}
        return cls(**{k: v for k, v in d.items() if k in names})


def tuned_options(record: Mapping[str, Any]) -> dict[str, float]:
    """The options a gains record of :mod:`baselines.tune` was tuned with: ``friction_compensation`` and
    ``speed_deadband`` [rad/s] (0 where the record has none: the files written before the option existed were
    tuned without it); the keyword arguments of :class:`CascadePID` of those names."""
    return {
        "friction_compensation": float(record.get("friction_compensation", 0.0)),
        "speed_deadband": float(record.get("speed_deadband_rad_s", 0.0)),
    }


#: The cascade's estimator trusts its model's flow balance less than the model-based controllers' (the pressure
#: disturbance's std 2e4 Pa per step, not 2e3): on ``noisy`` (20 plants) the tuned PIDs' ITAE is 2.0 and 1.5
#: with it against 6.5 and 7.0 with 2e3 (the adaptive LQI's ITAE 2.0 either way, its limit cycles 0.6 against 0.35)
CASCADE_PROCESS_STD = PROCESS_STD * np.array([1.0, 1.0, 1.0, 1.0, 1.0, 10.0, 1.0])


def cascade_estimator(config: TaskConfig) -> dict[str, Any]:
    """The keywords ``estimator`` and ``identifier`` of a :class:`CascadePID` for a task: a
    :class:`baselines.estimator.StateEstimator` of its conditions, predicting with a
    :class:`baselines.identifier.KernelIdentifier`'s plant (the box centre until the estimator engages), identified
    slowly under declared noise (:data:`baselines.estimator.SLOW_IDENTIFIER`); and ``speed_deadband``, under
    declared noise :data:`baselines.estimator.SPEED_DEADBAND` (else 0)."""
    est = StateEstimator(config, process_std=CASCADE_PROCESS_STD)
    ident = KernelIdentifier(config, 1)
    if est.filtering:
        ident.noise = est.identifier_noise(ident.noise, SLOW_IDENTIFIER)
    return {"estimator": est, "identifier": ident, "speed_deadband": SPEED_DEADBAND if est.filtering else 0.0}


class CascadePID(PhysicalController):
    """Speed PID around a swashplate-angle PID, with anti-windup, output limits and feedforwards.

    Set value: ``r_f``, the set value ``r`` through a first-order prefilter of time constant
    ``reference_tf`` on its jumps (a two-degree-of-freedom PID: a step of ``r`` then does not slam the plate
    across and ring the lightly damped hydraulic mode; the filter starts at the measured speed; a ramp or a sine
    passes as it is, :class:`SetValuePrefilter` at :data:`REFERENCE_JUMP_RATE`; ``prefilter.jump = 0`` lags every
    change, as before 0.9.0).
    Outer loop: ``theta_ref = clip(theta_ff(r_f) + PID_w(r_f - w_m), -theta_lim, theta_lim)``, where
    ``theta_ff`` is :func:`hydro_gym.equilibrium.angle_feedforward` of the set value on the nominal plant (the
    "speed -> angle reference" feedforward: the outer PID only corrects the model's error, and
    the limit keeps the reference inside the stops, so the inner loop never winds up against
    them). Inner loop: ``E = clip(E_ff + PID_theta(theta_ref - theta), -E_max, E_max)``, where
    ``E_ff`` is :func:`hydro_gym.equilibrium.holding_voltage` at ``theta_ref`` and the measured pressure (it cancels
    the pressure torque ``Kp1 P`` that makes the open-loop swashplate statically unstable
    between the stops) and the derivative acts on the measured swashplate speed. Both PIDs use
    back-calculation anti-windup against their own output limits.

    Args:
        gains: the eight gains (floats, or arrays of one value per batch element); default
            :class:`CascadeGains`' (a hand-tuned start, not the task's).
        dt: control period [s] (the task's ``dt``; :meth:`for_env` reads it from a task).
        max_voltage: voltage limit of the inner loop and the action scale [V] (the task's).
        angle_limit: limit of the angle reference [rad]; default the nominal stop.
        speed_feedforward: use ``theta_ff``.
        voltage_feedforward: use ``E_ff``.
        params: the nominal plant the feedforwards are computed from; default the paper's listing
            (:class:`hydro_gym.params.PlantParams`, the plant the shipped gains were tuned on).
        anti_windup: passed to both PIDs.
        friction_compensation: breakaway feedforward on the swashplate, as a fraction of the
            voltage ``R Tc_sw / Kt`` that overcomes its Coulomb friction (0: off). The swashplate
            sticks anywhere inside a band of +-``R Tc_sw / Kt`` (0.77 V on the listing's plant)
            around its holding voltage, so a small angle error alone cannot move it; this term
            adds ``fraction R Tc_sw / Kt clip((theta_ref - theta) / friction_band, -1, 1)`` while
            the plate is stuck (``|w_sw| <`` :data:`STUCK_PLATE_SPEED`).
        friction_band: angle error [rad] over which the compensation ramps to its full value.
        estimator: a :class:`baselines.estimator.StateEstimator` between the sensors and the loops (None: the
            measured signals as they come; :meth:`for_env` builds one for the task: the identity on an ideal
            drive). It filters the declared sensor noise and predicts through the loop delay: the speed PID,
            its derivative and the angle loop all act on the estimate.
        identifier: the plant the estimator predicts with (None: :attr:`params`, no load), updated from the
            estimator's transitions while it is engaged.
        speed_deadband: the speed PID acts on the speed error less this [rad/s] in magnitude (zero inside
            it, :func:`baselines.estimator.deadband`; 0: the error itself): under sensor noise the estimate's
            wander does not walk the swashplate through stick-slip.
    """

    def __init__(
        self,
        gains: CascadeGains | None = None,
        *,
        dt: float,
        max_voltage: float,
        angle_limit: float | None = None,
        speed_feedforward: bool = True,
        voltage_feedforward: bool = True,
        params: PlantParams | None = None,
        anti_windup: str = "back_calculation",
        friction_compensation: float = 0.0,
        friction_band: float = 1e-3,
        estimator: StateEstimator | None = None,
        identifier: KernelIdentifier | None = None,
        speed_deadband: float = 0.0,
    ) -> None:
        super().__init__(dt=dt, max_voltage=max_voltage)
        if not (math.isfinite(speed_deadband) and speed_deadband >= 0.0):
            raise ValueError(f"speed_deadband must be >= 0, got {speed_deadband!r}")
        self.speed_deadband = float(speed_deadband)
        self.estimator = estimator
        self.identifier = identifier
        self.gains = CascadeGains() if gains is None else gains
        self.params = PlantParams() if params is None else params
        self._row = coefficients(self.params)
        if not (math.isfinite(friction_compensation) and friction_compensation >= 0.0):
            raise ValueError(f"friction_compensation must be >= 0, got {friction_compensation!r}")
        if not (math.isfinite(friction_band) and friction_band > 0.0):
            raise ValueError(f"friction_band must be positive, got {friction_band!r}")
        p = self.params
        self.friction_voltage = friction_compensation * p.resistance_ohm * p.shaft_coulomb / p.torque_constant_nm_per_a
        self.friction_band = float(friction_band)
        dt = self.dt
        self.angle_limit = self.params.swash_stop_rad if angle_limit is None else float(angle_limit)
        self.speed_feedforward = speed_feedforward
        self.voltage_feedforward = voltage_feedforward
        g = self.gains
        self.speed_pid = PID(
            g.speed_kp,
            g.speed_ki,
            g.speed_kd,
            dt=dt,
            tf=g.speed_tf,
            u_min=-self.angle_limit,
            u_max=self.angle_limit,
            anti_windup=anti_windup,
        )
        self.angle_pid = PID(
            g.angle_kp,
            g.angle_ki,
            g.angle_kd,
            dt=dt,
            tf=g.angle_tf,
            u_min=-self.max_voltage,
            u_max=self.max_voltage,
            anti_windup=anti_windup,
        )
        tau = np.atleast_1d(np.asarray(g.reference_tf, dtype=np.float64))
        # Exact discretisation of the first-order lag; tau = 0 passes the set value through.
        gain = np.where(tau > 0.0, -np.expm1(-self.dt / np.maximum(tau, 1e-300)), 1.0)
        self.prefilter = SetValuePrefilter(gain, REFERENCE_JUMP_RATE * self.dt)

    @classmethod
    def for_env(
        cls, config: TaskConfig, gains: CascadeGains | None = None, *, speed_deadband: float = 0.0, **kwargs: Any
    ) -> CascadePID:
        """The cascade for a task (``env.unwrapped.config``): its control period, voltage limit and estimator.

        The estimator (:class:`baselines.estimator.StateEstimator` of the task's conditions) predicts with the
        task's base plant at the centre of its randomisation box. ``speed_deadband`` [rad/s] is the design's own
        (a cascade tuned with one, :func:`baselines.tune.tune`); under declared noise the dead band is at least
        :data:`baselines.estimator.SPEED_DEADBAND`.
        """
        est = cascade_estimator(config)
        est["speed_deadband"] = max(float(speed_deadband), est["speed_deadband"])
        return cls(gains, dt=config.dt, max_voltage=config.max_voltage, **{**est, **kwargs})

    def _memory_rows(self) -> int:
        return int(np.size(self.speed_pid.integral))

    def _forget(self, mask: npt.NDArray[np.bool_] | None) -> None:
        """Zero both PIDs' memories and restart the prefilter (of the rows in ``mask``; None: all)."""
        self.speed_pid.reset(mask)
        self.angle_pid.reset(mask)
        if self.estimator is not None:
            self.estimator.reset(mask)
        if self.identifier is not None:
            m = np.ones(self.identifier.n, dtype=bool) if mask is None else np.asarray(mask, dtype=bool).reshape(-1)
            if m.size != self.identifier.n:
                self.identifier.resize(m.size)
            self.identifier.reset(m)
        self.prefilter.reset(mask)

    def voltage(self, signals: Signals) -> FloatArray:
        """DC-motor voltage [V] from the set value and the measured speed, angle, swash speed, pressure."""
        if self.estimator is not None:
            signals = self._estimated(signals)
        w = np.asarray(signals["motor_speed"], dtype=np.float64)
        r = self.prefilter(signals["reference"], w)
        theta_ff = angle_feedforward(self._row, r) if self.speed_feedforward else 0.0
        theta_ref = self.speed_pid.update(deadband(r - w, self.speed_deadband), measurement=w, feedforward=theta_ff)
        theta = np.asarray(signals["swash_angle"], dtype=np.float64)
        e_ff: Any = holding_voltage(self._row, theta_ref, signals["pressure"]) if self.voltage_feedforward else 0.0
        e_theta = theta_ref - theta
        if self.friction_voltage:
            # only while the plate sticks: a moving plate feels its (smaller) kinetic friction
            # through the loop already, and a relay term on a moving plate drives a limit cycle
            stuck = np.abs(np.asarray(signals["swash_speed"], dtype=np.float64)) < STUCK_PLATE_SPEED
            e_ff = e_ff + stuck * self.friction_voltage * np.clip(e_theta / self.friction_band, -1.0, 1.0)
        return self.angle_pid.update(e_theta, rate=signals["swash_speed"], feedforward=e_ff)

    def _estimated(self, signals: Signals) -> Signals:
        """``signals`` with the plant state replaced by the estimator's where it is engaged (else as given)."""
        est = self.estimator
        assert est is not None
        y = observed_state(signals)
        n = y.shape[0]
        volts = np.broadcast_to(np.asarray(signals.get("prev_action", 0.0), dtype=np.float64), (n,)) * self.max_voltage
        ident = self.identifier
        if ident is None:
            x = est.observe(y, volts, coefficients(self.params)[None, :], np.zeros(n))
        else:
            if ident.n != n:
                ident.resize(n)
            x = est.observe(y, volts, ident.rows(), ident.theta[:, 2])
        if not est.engaged.any():
            return signals
        if ident is not None:
            if est.changed.any():
                ident.reset(est.changed)
            x0, v_applied, y1, valid = est.transition()
            ident.update(x0, v_applied, y1, valid & est.engaged)
        return {**signals, **{k: x[:, i] for i, k in enumerate(STATE_SIGNALS)}}
