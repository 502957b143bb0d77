"""LQI: a linear-quadratic regulator with integral action on ``hydro_gym.linearize``, gain-scheduled.

For a grid of set values ``r`` (both signs), the plant is linearised at its operating point
(:func:`hydro_gym.equilibrium.operating_point`, no load; the swashplate taken as just slipping, so the
linear model is that of the moving plate, not of the stuck branch), discretised with a zero-order hold
at the env's period, and augmented with the integral of the speed error. The gain
``K = dlqr(Ad, Bd, Q, R)`` (python-control) weighs each state by Bryson's rule. At run time
``E = E*(r) - K [x - x*(r); z]``, clipped to the voltage limit, with the integrator frozen while the
output saturates and pushes further (conditional anti-windup), behind a first-order set-value
prefilter. Both controllers see only the decoded observation, like the PIDs.

* :class:`LQI` (report row ``lqi``): the nominal plant; the nearest set value's gain and operating point.
* :class:`AdaptiveLQI` (``lqi_adaptive``): the adaptive MPC's :class:`baselines.identifier.KernelIdentifier`
  estimates pump speed, bulk modulus and load torque online; the gain is interpolated in a table of
  :func:`lqi_gains` over (pump speed, bulk modulus, set value) built once per process
  (:func:`gain_table`), and the operating point is ``operating_point`` of the estimated plant at the
  filtered set value under the estimated load (the load's feedforward). Between the sensors and the identifier
  sits :class:`baselines.estimator.StateEstimator`; where it is engaged (declared noise, a found delay),
  :class:`SettledHold` gives a settled, stuck plate its voltage again rather than the law's.

What they assume: a smooth plant. Coulomb friction and the stick band of the swashplate are outside
any linearisation, and no breakaway compensation is added: the settled loop rests at the edge of the
stick band (``docs/MPC.md``, "The linear-quadratic baseline"). :class:`LQI` assumes the nominal plant,
:class:`AdaptiveLQI` a plant whose pump speed, bulk modulus and load are what changes (the rest is the
env's base plant), identifiable from the transients it sees.
"""

from __future__ import annotations

import functools
from dataclasses import replace
from typing import Any

import numpy as np
import numpy.typing as npt

from baselines.estimator import SLOW_IDENTIFIER, SPEED_DEADBAND, StateEstimator, deadband
from baselines.identifier import KernelIdentifier
from baselines.pid import REFERENCE_JUMP_RATE, STUCK_PLATE_SPEED, PhysicalController, SetValuePrefilter, Signals
from hydro_gym.controllers import PlantEstimate
from hydro_gym.dynamics import Input, State, linearize
from hydro_gym.envs.config import TaskConfig
from hydro_gym.envs.spec import STATE_SIGNALS, observed_state
from hydro_gym.equilibrium import operating_point
from hydro_gym.params import PlantParams

__all__ = [
    "BRYSON",
    "ADAPTIVE_BRYSON",
    "LQI",
    "AdaptiveLQI",
    "lqi_gains",
    "gain_table",
    "lqi",
    "lqi_adaptive",
    "SettledHold",
    "HOLD_BAND",
]

FloatArray = npt.NDArray[np.float64]

#: Bryson's rule: the largest acceptable deviation of each state, the integral and the input.
#: Chosen on the design plants (``report.design_eval``, 20 + 10 plants): with 24 V / 2 rad/s / 0.02 rad / 0.2 rad
#: the loop limit-cycled on most randomised plants (ITAE 65); these weights are the most aggressive of four
#: tried that stayed stable over the box (ITAE 0.91, overshoot 13 %, with the 0.07 s prefilter).
BRYSON = {
    "current": 3.0,  # A
    "swash_speed": 10.0,  # rad/s
    "swash_angle": 0.1,  # rad
    "pressure": 5.0e6,  # Pa
    "motor_speed": 5.0,  # rad/s
    "integral": 0.5,  # rad (speed error integrated over time)
    "voltage": 3.0,  # V
}
#: the adaptive LQI's changes to BRYSON, on the same design plants: with the plant identified, an integral
#: weight of 0.25 rad gives random-plant ITAE 0.34 (0.5 rad: 1.04; 0.25 rad with motor speed 2.5 rad/s: 0.79),
#: where the nominal LQI gets worse with it (1.03 -> 1.23, settled 0.95 -> 0.75): see docs/MPC.md
ADAPTIVE_BRYSON = {"integral": 0.25}


def lqi_gains(
    params: PlantParams, references: npt.ArrayLike, dt: float, bryson: dict[str, float] | None = None
) -> tuple[FloatArray, FloatArray, FloatArray]:
    """Gains ``K (n, 6)``, operating states ``x* (n, 5)`` and voltages ``E* (n,)`` for each set value."""
    import control
    from scipy.signal import cont2discrete

    b = {**BRYSON, **(bryson or {})}
    refs = np.atleast_1d(np.asarray(references, dtype=np.float64))
    xs, es = operating_point(params, refs, 0.0)
    # Bryson's rule as a change of units (x = S x^, u = s_u u^, Q^ = I, R^ = 1): the pressure is 1e6 times
    # the current in SI, which the Riccati solver does not survive unscaled
    sx = np.array([b[k] for k in (*STATE_SIGNALS, "integral")])
    su = b["voltage"]
    gains = []
    for x, e, ref in zip(xs, es, refs, strict=True):
        xl = x.copy()
        # the slipping branch, not the stuck one: a speed outside the plant's Karnopp window
        xl[State.SWASH_SPEED] = max(1e-2, 2.0 * params.stick_window_rad_s) * np.sign(ref or 1.0)
        a, bm = linearize(xl, np.array([e, 0.0]), params)
        ad, bd, *_ = cont2discrete((a, bm[:, [Input.VOLTAGE]], np.eye(5), np.zeros((5, 1))), dt, method="zoh")
        # z_{k+1} = z_k + dt (r - w): the augmented state is [x - x*; z]
        aa = np.zeros((6, 6))
        aa[:5, :5] = ad
        aa[5, State.MOTOR_SPEED] = -dt
        aa[5, 5] = 1.0
        ba = np.vstack([bd, [[0.0]]])
        a_hat = aa * (sx[None, :] / sx[:, None])
        b_hat = ba * (su / sx[:, None])
        k_hat, _, _ = control.dlqr(a_hat, b_hat, np.eye(6), np.eye(1))
        gains.append(su * np.asarray(k_hat, dtype=np.float64).reshape(6) / sx)
    return np.array(gains), np.asarray(xs, dtype=np.float64), np.asarray(es, dtype=np.float64)


#: a set value counts as reachable on a plant while its operating angle stays within this fraction of the
#: stop (beyond it the linearisation would sit on the stop's branch, where the plate does not move)
REACH = 0.95


@functools.lru_cache(maxsize=8)
def _gain_table(
    base: PlantParams,
    pump: tuple[float, ...],
    bulk: tuple[float, ...],
    refs: tuple[float, ...],
    dt: float,
    bryson: tuple[tuple[str, float], ...],
) -> FloatArray:
    table = np.empty((len(pump), len(bulk), len(refs), 6))
    r = np.asarray(refs)
    for i, w in enumerate(pump):
        for j, b in enumerate(bulk):
            # the plant KernelIdentifier's estimate stands for (coefficient_rows of base, pump, bulk)
            p = replace(base, pump_speed_rad_s=w, bulk_modulus_pa=b)
            x, _ = operating_point(p, r, 0.0, clip=False)
            ok = np.abs(x[:, State.SWASH_ANGLE]) <= REACH * p.swash_stop_rad
            if not ok[0]:
                raise ValueError(f"set value {r[0]} rad/s is beyond the reach of the plant (pump {w}, bulk {b})")
            k, _, _ = lqi_gains(p, r[ok], dt, dict(bryson))
            table[i, j, ok] = k
            # beyond the plant's reach (full stroke): the gain of its fastest reachable set value
            table[i, j, ~ok] = k[-1]
    table.flags.writeable = False
    return table


def gain_table(
    base: PlantParams,
    pump: npt.ArrayLike,
    bulk: npt.ArrayLike,
    refs: npt.ArrayLike,
    dt: float,
    bryson: dict[str, float] | None = None,
) -> FloatArray:
    """LQI gains ``(n_pump, n_bulk, n_ref, 6)`` of ``base`` over a grid of pump speeds, bulk moduli and set values.

    Each node is :func:`lqi_gains` on ``replace(base, pump_speed_rad_s=w, bulk_modulus_pa=b)`` at set
    value ``r`` (ascending, positive: the plant is odd, so the gain of ``-r`` is that of ``r``). A set
    value the plant cannot reach off the stop gets the gain of its fastest reachable one. Cached per
    process (the report builds the controller once per scenario); the array is read-only.
    """
    key = tuple(sorted({**BRYSON, **(bryson or {})}.items()))
    as_tuple = lambda a: tuple(float(v) for v in np.atleast_1d(np.asarray(a, dtype=np.float64)))  # noqa: E731
    return _gain_table(base, as_tuple(pump), as_tuple(bulk), as_tuple(refs), float(dt), key)


def _bracket(nodes: FloatArray, v: FloatArray) -> tuple[npt.NDArray[np.intp], FloatArray]:
    """Lower node index and weight of the upper node for linear interpolation, clamped to the grid."""
    v = np.clip(v, nodes[0], nodes[-1])
    i = np.clip(np.searchsorted(nodes, v, side="right") - 1, 0, nodes.size - 2)
    return i, (v - nodes[i]) / (nodes[i + 1] - nodes[i])


#: The settled hold's band [rad/s] (:class:`SettledHold`): the LQI settles well inside it on an ideal sensor.
HOLD_BAND = 0.1
#: Memory [control steps] of the hold's running mean error.
HOLD_MEMORY = 20
#: A held row releases when its mean error leaves this many bands ...
HOLD_RELEASE = 3.0
#: ... or its error this many, at once (a load step, a disturbance).
HOLD_KICK = 10.0


class SettledHold:
    """Give the same voltage again while a settled swashplate sticks: the adaptive LQI's, under an estimate.

    A row enters the hold when its set value did not change over the step, both its speed error and the error's
    running mean since the set value last changed (memory :data:`HOLD_MEMORY` steps) are within ``band``, and its
    estimated swashplate speed is below :data:`baselines.pid.STUCK_PLATE_SPEED`. The plate stuck under the voltage
    the hold gave last step (its own output: under a residual agent the agent's share stays the agent's), and
    giving it again keeps the plate, and at a steady pressure the speed, where it is; the
    law runs on underneath, its integrator too, so a released row resumes with the law's voltage of that step
    (with the integrator frozen instead, ITAE on 100 design plants 0.48 for 0.47 on ``delayed``, 1.57 for 1.54
    on ``noisy``). It releases when the set value changes, when the mean error leaves
    :data:`HOLD_RELEASE` bands (a plate creeping on its stick band's edge moves the speed by about 0.1 rad/s per
    0.6 s), or at once when the error leaves :data:`HOLD_KICK` bands (a load step).

    Why: the LQI settles with the plate on the edge of its stick band (the drive torque at breakaway). Through an
    untold delay the estimator predicts the state with the identified plant, and where that prediction crosses
    the friction's breakaway the estimate jumps by 0.1-0.2 rad/s; the LQI answers by 0.1-0.2 V, the plate
    slips and the loop hunts through stick-slip (4 % of 100 ``delayed`` design plants, 6 % of the report's).
    Under sensor noise the estimate's wander does the same more rarely (2 % of 100 ``noisy`` design plants), and
    moves the voltage by 0.006 of the action scale (0.15 V) per step RMS. The voltage held is not the stick band's
    centre: at the tasks' integration a change of the current at the band's edge, towards the centre too, slips
    the plate by 1-9 mrad (the kernel's numerical kick, docs/MODEL.md, "A numerical kick at the stick band").

    Args:
        band: the speed error [rad/s] within which a row holds.
    """

    def __init__(self, band: float = HOLD_BAND) -> None:
        if not (np.isfinite(band) and band > 0.0):
            raise ValueError(f"band must be a positive number [rad/s], got {band!r}")
        self.band = float(band)
        self.decay = 1.0 - 1.0 / HOLD_MEMORY
        self.reset()

    def reset(self, mask: npt.NDArray[np.bool_] | None = None) -> None:
        """Release the rows in ``mask`` (None: all) and forget their set values."""
        if mask is None:
            self.holding: Any = False
            self.held: Any = 0.0
            self.mean: Any = 0.0
            self._ref: Any = np.nan
            self._out: Any = np.nan
            return
        m = np.asarray(mask, dtype=bool).reshape(-1)
        for name, fresh in (("holding", False), ("held", 0.0), ("mean", 0.0), ("_ref", np.nan), ("_out", np.nan)):
            old = np.asarray(getattr(self, name))
            # a fresh (scalar) memory broadcasts; one of another batch size starts over
            a = np.array(np.broadcast_to(old if old.ndim == 0 or old.size == m.size else fresh, m.shape))
            a[m] = fresh
            setattr(self, name, a)

    def __call__(
        self,
        volts: FloatArray,
        error: FloatArray,
        plate_speed: FloatArray,
        reference: FloatArray,
        active: npt.NDArray[np.bool_],
    ) -> FloatArray:
        """The voltage [V] to give: the loop's ``volts`` where a row does not hold, the held one where it does.

        ``error``: the set value less the speed estimate [rad/s]; ``plate_speed``: the estimated swashplate speed
        [rad/s]; ``reference``: the (unfiltered) set value; ``active``: the rows where the hold may act (the others
        release and pass ``volts``). :attr:`holding` marks the rows held this step.
        """
        n = np.shape(volts)[0]
        r = np.asarray(reference, dtype=np.float64)
        same = np.broadcast_to(self._ref, (n,)) == r  # nan (a fresh row) is never equal
        mean = np.where(same, self.decay * np.broadcast_to(self.mean, (n,)) + (1.0 - self.decay) * error, error)
        calm = same & active
        holding = np.broadcast_to(self.holding, (n,)) & calm & (np.abs(mean) <= HOLD_RELEASE * self.band)
        holding &= np.abs(error) <= HOLD_KICK * self.band
        enter = ~holding & calm & (np.abs(mean) <= self.band) & (np.abs(error) <= self.band)
        enter &= np.abs(plate_speed) < STUCK_PLATE_SPEED
        held = np.where(enter, np.broadcast_to(self._out, (n,)), np.broadcast_to(self.held, (n,)))
        holding = holding | enter
        out = np.where(holding, held, volts)
        self.holding, self.held, self.mean, self._ref, self._out = holding, held, mean, r.copy(), out
        return out


class LQI(PhysicalController):
    """The scheduled LQI (see the module docstring); batched over plants like the PIDs.

    :attr:`estimator` is None here (the measured state); :class:`AdaptiveLQI` sets one.

    Args:
        params: the plant it is designed on (the task's ``base_params``: :func:`lqi`).
        dt: the control period [s] of the discretisation and the integrator.
        max_voltage: the voltage limit and action scale [V].
        grid: positive set values [rad/s] of the gain table (default 19 over 5-95 rad/s).
        bryson: Bryson weights overriding :data:`BRYSON`.
        reference_tf: the set-value prefilter's time constant [s].
    """

    estimator: StateEstimator | None = None

    def __init__(
        self,
        params: PlantParams,
        *,
        dt: float,
        max_voltage: float,
        grid: npt.ArrayLike | None = None,
        bryson: dict[str, float] | None = None,
        reference_tf: float = 0.07,
    ) -> None:
        super().__init__(dt=dt, max_voltage=max_voltage)
        self.params = params
        # set values off the stop (the nominal plant reaches about 110 rad/s at full stroke)
        g = np.linspace(5.0, 95.0, 19) if grid is None else np.asarray(grid, dtype=np.float64)
        self._design(g, bryson)
        self._z: Any = 0.0
        # the cascade PID's set-value prefilter (a first-order lag on the set value's jumps, started at the
        # measured speed; a ramp or a sine passes as it is)
        gain = -np.expm1(-self.dt / reference_tf) if reference_tf > 0 else 1.0
        self.prefilter = SetValuePrefilter(gain, REFERENCE_JUMP_RATE * self.dt)
        #: the speed error [rad/s] the law ignores (:func:`baselines.estimator.deadband` on the speed deviation
        #: and the integrated error; 0: none, the plain LQI's)
        self.speed_deadband = 0.0
        #: the settled hold (:class:`SettledHold`; None: none, the plain LQI's)
        self.hold: SettledHold | None = None

    def _design(self, grid: FloatArray, bryson: dict[str, float] | None) -> None:
        """The gain table: one gain and operating point per set value of ``+-grid``, on :attr:`params`."""
        self.grid = np.concatenate([-grid[::-1], grid])
        self.k, self.x_op, self.e_op = lqi_gains(self.params, self.grid, self.dt, bryson)

    def _schedule(self, ref: FloatArray, x: FloatArray, signals: Signals) -> tuple[FloatArray, FloatArray, FloatArray]:
        """Gains ``(n, 6)``, operating states ``(n, 5)`` and voltages ``(n,)`` for the filtered set values."""
        j = np.abs(self.grid[None, :] - ref[:, None]).argmin(axis=1)
        return self.k[j], self.x_op[j], self.e_op[j]

    def _state(self, signals: Signals) -> FloatArray:
        """The plant state ``(n, 5)`` the law acts on: the decoded observation."""
        return observed_state(signals)

    def _memory_rows(self) -> int:
        return int(np.size(self._z))

    def _forget(self, mask: npt.NDArray[np.bool_] | None) -> None:
        """Zero the integrators and restart the prefilter (of the plants in ``mask``; None: all)."""
        if mask is None or np.ndim(self._z) == 0:
            self._z = 0.0
            self.prefilter.reset()
        else:
            m = np.asarray(mask, dtype=bool)
            z = np.array(np.broadcast_to(self._z, m.shape), dtype=np.float64)
            z[m] = 0.0
            self._z = z
            self.prefilter.reset(m)
        if self.hold is not None:
            self.hold.reset(mask)

    def voltage(self, signals: Signals) -> FloatArray:
        """DC-motor voltage [V] from the set value and the measured state."""
        raw = np.atleast_1d(np.asarray(signals["reference"], dtype=np.float64))
        x = self._state(signals)  # (n, 5) in State order
        ref = self.prefilter(raw, x[:, State.MOTOR_SPEED])
        k, x_op, e_op = self._schedule(ref, x, signals)
        z = np.broadcast_to(np.asarray(self._z, dtype=np.float64), ref.shape).copy()
        dev = np.concatenate([x - x_op, z[:, None]], axis=1)
        if self.speed_deadband:
            dev[:, State.MOTOR_SPEED] = deadband(dev[:, State.MOTOR_SPEED], self.speed_deadband)
        u = e_op - np.einsum("ij,ij->i", k, dev)
        v = np.clip(u, -self.max_voltage, self.max_voltage)
        e = ref - x[:, State.MOTOR_SPEED]
        # conditional anti-windup: integrate unless the output saturates and the error pushes further
        pushing = (u != v) & (np.sign(e) == np.sign(u - e_op))
        self._z = np.where(pushing, z, z + self.dt * deadband(e, self.speed_deadband))
        self._last = (k, dev, e_op)
        est = self.estimator
        if self.hold is None or est is None:
            return v
        # every step, so a row whose estimator disengages releases (and returns the law's voltage exactly)
        return self.hold(v, raw - x[:, State.MOTOR_SPEED], x[:, State.SWASH_SPEED], raw, est.engaged)


class AdaptiveLQI(LQI):
    """The LQI scheduled on the identified plant: pump speed, bulk modulus, load torque and set value.

    A :class:`baselines.identifier.KernelIdentifier` (the adaptive MPC's) estimates the pump speed, the bulk
    modulus and the load torque of each plant from consecutive observations and the applied voltage
    (the observation's previous action), starting at the centre of the env's box. Each step the gain
    is interpolated (trilinear) in :func:`gain_table` at the estimate and the filtered set value, and the
    operating point is :func:`hydro_gym.equilibrium.operating_point` of the estimated plant at the set
    value under the estimated load (the load's feedforward). The prefilter, the control law and the
    anti-windup are :class:`LQI`'s. Where the estimator is engaged (declared noise, a found delay),
    :class:`SettledHold` may replace the law's voltage: within :data:`HOLD_BAND` of the set value, or half the
    speed dead band under declared noise.

    Args:
        cfg: the env configuration (base plant, period, voltage limit, randomisation box).
        pump_grid: pump speeds [rad/s] of the table (default: 5 over the box widened by 20 % each side).
        bulk_grid: bulk moduli [Pa] of the table (default: 4, geometric, over 0.8x-1.2x the box).
        grid: positive set values [rad/s] of the table (default: 10 over 5-95 rad/s; the gains change by
            a few % over the range, so 10 rad/s between nodes loses nothing to the interpolation).
        bryson: Bryson weights overriding :data:`BRYSON` (default :data:`ADAPTIVE_BRYSON`).
        reference_tf: the set-value prefilter's time constant [s].
        schedule_band: deadband of the scheduled estimate: pump [rad/s], bulk [GPa], load [N m]; the
            schedule follows the identifier only where it moved further than this (:attr:`plant`).
        schedule_std: ... and where the identifier's standard deviation is below this (same units).
    """

    estimator: StateEstimator

    def __init__(
        self,
        cfg: TaskConfig,
        *,
        pump_grid: npt.ArrayLike | None = None,
        bulk_grid: npt.ArrayLike | None = None,
        grid: npt.ArrayLike | None = None,
        bryson: dict[str, float] | None = None,
        reference_tf: float = 0.07,
        schedule_band: tuple[float, float, float] = (0.5, 0.02, 0.05),
        schedule_std: tuple[float, float, float] = (1.0, 0.1, 0.05),
    ) -> None:
        self.cfg = cfg
        lo, hi = self.cfg.pump_speed_range
        self.pump_grid = (
            np.linspace(lo - 0.2 * (hi - lo), hi + 0.2 * (hi - lo), 5)
            if pump_grid is None
            else np.asarray(pump_grid, dtype=np.float64)
        )
        blo, bhi = self.cfg.bulk_modulus_range
        self.bulk_grid = (
            np.geomspace(0.8 * blo, 1.2 * bhi, 4) if bulk_grid is None else np.asarray(bulk_grid, dtype=np.float64)
        )
        grid = np.linspace(5.0, 95.0, 10) if grid is None else grid
        bryson = ADAPTIVE_BRYSON if bryson is None else bryson
        self.schedule_band = np.asarray(schedule_band, dtype=np.float64)
        self.schedule_std = np.asarray(schedule_std, dtype=np.float64)
        self.ident = KernelIdentifier(self.cfg, 1)
        # between the sensors and the identifier (baselines.estimator; the identity on an ideal drive)
        self.estimator = StateEstimator(self.cfg, 1)
        if self.estimator.filtering:
            # slowly: the filter predicts with this plant (baselines.estimator.SLOW_IDENTIFIER)
            self.ident.noise = self.estimator.identifier_noise(self.ident.noise, SLOW_IDENTIFIER)
        self._resize_identifier(1)
        super().__init__(
            self.cfg.base_params,
            dt=self.cfg.dt,
            max_voltage=self.cfg.max_voltage,
            grid=grid,
            bryson=bryson,
            reference_tf=reference_tf,
        )
        if self.estimator.filtering:
            # the estimate's wander does not walk the plate through stick-slip (baselines.estimator.SPEED_DEADBAND)
            self.speed_deadband = SPEED_DEADBAND
        # where the estimator is engaged, a settled plate keeps its voltage (SettledHold); under declared noise
        # within half the speed dead band
        self.hold = SettledHold(0.5 * SPEED_DEADBAND if self.estimator.filtering else HOLD_BAND)

    def _design(self, grid: FloatArray, bryson: dict[str, float] | None) -> None:
        self.grid = np.asarray(grid, dtype=np.float64)
        self.table = gain_table(self.params, self.pump_grid, self.bulk_grid, self.grid, self.dt, bryson)

    def _resize(self, n: int) -> None:
        """Fresh memory for ``n`` plants: the identifier, the scheduled estimate, the integrators."""
        self._resize_identifier(n)
        LQI._forget(self, None)

    def _resize_identifier(self, n: int) -> None:
        self.ident.resize(n)
        self.estimator.resize(n)
        self.plant = self.ident.theta.copy()
        self.prev_x = np.zeros((n, State.SIZE))
        self.has_prev = np.zeros(n, dtype=bool)

    def estimate(self) -> PlantEstimate:
        """The identifier's estimate of the plants (the schedule follows it through a deadband: :attr:`plant`)."""
        return self.ident.estimate()

    def _forget(self, mask: npt.NDArray[np.bool_] | None) -> None:
        """Zero the integrators and forget the plant estimates (of the plants in ``mask``; None: all)."""
        super()._forget(mask)
        m = np.ones(self.ident.n, dtype=bool) if mask is None else np.asarray(mask, dtype=bool).reshape(-1)
        if m.size != self.ident.n:
            self._resize_identifier(m.size)
        self.ident.reset(m)
        self.estimator.reset(m)
        self.plant[m] = self.ident.theta0
        self.has_prev[m] = False

    def _state(self, signals: Signals) -> FloatArray:
        """The estimator's state (:class:`baselines.estimator.StateEstimator`, at the identifier's plant)."""
        y = observed_state(signals)
        n = y.shape[0]
        if self.ident.n != n:  # voltage() called without predict (simulate): the batch decides the size
            self._resize_identifier(n)
        applied = np.broadcast_to(np.asarray(signals["prev_action"], dtype=np.float64), (n,)) * self.max_voltage
        return self.estimator.observe(y, applied, self.ident.rows(), self.ident.theta[:, 2])

    def gains(self, ref: npt.ArrayLike, plant: FloatArray | None = None) -> FloatArray:
        """Gains ``(n, 6)`` at set values ``ref`` and plants ``(n, 3)`` (default: the scheduled estimate), trilinear."""
        th = self.plant if plant is None else np.atleast_2d(plant)
        (i, a), (j, b), (k, c) = (
            _bracket(self.pump_grid, th[:, 0]),
            _bracket(self.bulk_grid / 1e9, th[:, 1]),  # in GPa, as the identifier holds it
            _bracket(self.grid, np.abs(np.asarray(ref, dtype=np.float64))),
        )
        out = np.zeros((th.shape[0], 6))
        for di, wa in ((0, 1.0 - a), (1, a)):
            for dj, wb in ((0, 1.0 - b), (1, b)):
                for dk, wc in ((0, 1.0 - c), (1, c)):
                    out += (wa * wb * wc)[:, None] * self.table[i + di, j + dj, k + dk]
        return out

    def _schedule(self, ref: FloatArray, x: FloatArray, signals: Signals) -> tuple[FloatArray, FloatArray, FloatArray]:
        n = ref.shape[0]
        if self.ident.n != n:  # voltage() called without predict (simulate): the batch decides the size
            self._resize_identifier(n)
        applied = np.broadcast_to(np.asarray(signals["prev_action"], dtype=np.float64), (n,)) * self.max_voltage
        se = self.estimator
        engaged = se.engaged
        if not engaged.any():
            self.ident.update(self.prev_x, applied, x, self.has_prev)
        else:
            # engaged rows learn from the estimator's transition (the voltage applied over it, the noise
            # declared); a row whose delay was just found forgets what it learnt on mistimed transitions
            if se.changed.any():
                self.ident.reset(se.changed)
                self.plant[se.changed] = self.ident.theta0
            self.ident.update(self.prev_x, applied, x, self.has_prev & ~engaged)
            x0, v_applied, y, valid = se.transition()
            self.ident.update(x0, v_applied, y, valid & engaged)
        self.prev_x = x.copy()
        self.has_prev[:] = True
        # the schedule follows the estimate only where it is identified (its standard deviation below
        # schedule_std: at a steady speed the bulk modulus is unobservable and its estimate wanders) and
        # moved beyond a deadband: the settled loop rests at the edge of the swashplate's stick band,
        # where the estimate's jitter (1e-4 V through the gains) would start a slip
        # (a collapsed variance can come out a rounding error below zero: that is certainty, not NaN)
        est = self.ident.estimate()
        theta = est.theta
        moved = (est.std < self.schedule_std) & (np.abs(theta - self.plant) > self.schedule_band)
        self.plant = np.where(moved, theta, self.plant)
        x_op, e_op = operating_point(self.ident.rows(self.plant), ref, self.plant[:, 2])
        return self.gains(ref), x_op, e_op


def lqi(cfg: TaskConfig, seed: int = 0) -> LQI:
    """The report's ``lqi`` row: the scheduled LQI at ``cfg``'s period and voltage limit."""
    return LQI(cfg.base_params, dt=cfg.dt, max_voltage=cfg.max_voltage)


def lqi_adaptive(cfg: TaskConfig, seed: int = 0) -> AdaptiveLQI:
    """The report's ``lqi_adaptive`` row: the LQI scheduled on the identified plant, for ``cfg``."""
    return AdaptiveLQI(cfg)
