"""Sampled model-predictive control of the hydraulic speed drive, with online identification.

Three variants of one controller (:class:`SampledMPC`), built for an env configuration by
:func:`mpc_adaptive`, :func:`mpc_oracle` and :func:`mpc_nominal`:

* ``adaptive``: no privileged information. The pump speed, the bulk modulus and the load torque
  are identified online from consecutive observations (:class:`KernelIdentifier`), starting at
  the centre of the env's randomisation box.
* ``oracle``: the true pump speed and bulk modulus of each episode, handed over through
  :meth:`SampledMPC.set_plants` after each reset (the ceiling: what any controller could reach
  with the plant known; labelled as such wherever it is reported). Only the load is identified.
* ``nominal``: the paper's nominal plant, nothing identified (what a model-based design on the
  datasheet alone gives off-nominal).

Each decision rolls about a hundred candidate plans per plant over a receding horizon of 0.15 s
through the project's own plant step (``hydro_gym.dynamics``; all plants x candidates in one
compiled call, :func:`baselines.mpc_cost.rollout_cost`), scores them, applies the first action of the best and
keeps the plan as the warm start of the next decision. See ``docs/MPC.md`` for the design and the
numbers.
"""

from __future__ import annotations

import time
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np
import numpy.typing as npt

from baselines.identifier import KernelIdentifier
from baselines.mpc_cost import LAW as _LAW
from baselines.mpc_cost import OPEN as _OPEN
from baselines.mpc_cost import holding_voltage_at as _holding_voltage
from baselines.mpc_cost import rollout_cost as _rollout_kernel
from hydro_gym.controllers import BatchController, PlantEstimate
from hydro_gym.dynamics import Coef as P  # kernel columns
from hydro_gym.dynamics import State
from hydro_gym.envs.config import TaskConfig
from hydro_gym.envs.spec import observed_state
from hydro_gym.equilibrium import operating_point

__all__ = [
    "MPCConfig",
    "default_tuning",
    "KernelIdentifier",
    "SampledMPC",
    "mpc_adaptive",
    "mpc_oracle",
    "mpc_nominal",
    "VARIANTS",
]

FloatArray = npt.NDArray[np.float64]
VARIANTS = ("adaptive", "oracle", "nominal")
#: candidate plans, one row per (plant, candidate) over the horizon: step kind, open voltage, law gain, angle offset
Plans = tuple[npt.NDArray[np.int8], FloatArray, FloatArray, FloatArray]


@dataclass(frozen=True)
class MPCConfig:
    """Tuning of :class:`SampledMPC` (the plant limits and period come from the TaskConfig)."""

    horizon: int = 30  # control steps (30 x 5 ms = 0.15 s)
    bang_steps: tuple[int, ...] = (1, 2, 3, 4, 6, 8)  # full-stroke burst lengths [steps]
    brake_steps: tuple[int, ...] = (0, 1, 2)  # full reverse steps after a burst
    pulse_amplitudes: tuple[float, ...] = tuple(np.geomspace(0.3, 10.0, 14).tolist())  # V beyond the hold
    two_step_pulse_max: float = 3.0  # V; two-step pulses only up to this amplitude
    law_gains: tuple[float, ...] = (100.0, 250.0)  # angle-law gains [V/rad]
    flat_rise_s: tuple[float, ...] = (0.015, 0.02, 0.025, 0.03, 0.04, 0.055, 0.075)  # flat-trajectory rise times
    flat_lead_s: tuple[float, ...] = (0.0, 0.005, 0.01, 0.015)  # the angle target leads the speed trajectory [s]
    ramp_steps: tuple[int, ...] = (2, 3, 4, 6, 8, 11, 15, 20)  # target-ramp durations [steps]
    ramp_overshoot: tuple[float, ...] = (0.01, 0.03)  # rad beyond the reference angle
    ramp_overshoot_steps: tuple[int, ...] = (2, 4, 6, 8)
    friction_comp_rad: float = 1e-3  # angle error at which the law's Coulomb compensation is full
    law_damping_s: float = 0.004  # derivative time of the angle law [s]
    terminal_weight_steps: float = 400.0  # the steady error after the horizon counts this many steps ...
    terminal_window_s: float = 0.2  # ... within this time of a reference change; after it (a disturbance) ...
    late_terminal_weight_steps: float = 60.0  # ... this many (a fresh load estimate makes the target angle uncertain)
    settled_terminal_weight_steps: float = 1500.0  # the same for a settled plant (within fine_band, plate at rest)
    terminal_ring_steps: float = 10.0  # the pressure/inertia mode's final amplitude counts this many steps
    time_weight_floor_s: float = 0.2  # errors weigh max(t, floor): ITAE's time weight, floored
    overshoot_weight: float = 10.0  # extra weight of overshoot over |e|
    overshoot_sq_weight: float = 5.0  # weight of overshoot^2 [per rad/s], against tall peaks
    swash_speed_weight: float = 2.0  # terminal |w_sw| [per rad/s], in rad/s of speed error
    action_change_weight: float = 0.02  # per (delta action)^2, in rad/s of speed error
    posicast_shares: tuple[float, ...] = (0.5,)  # share of the angle step taken at once
    posicast_steps: tuple[int, ...] = (2, 3, 4, 5, 6, 7, 8, 9, 10)  # delay of the rest [steps]
    coast_levels: tuple[float, ...] = (24.0, 12.0)  # V toward the reference: bursts followed by holding (coasting)
    coast_steps: tuple[int, ...] = (1, 2, 3, 4, 6)
    coast_brake_level: float = 24.0  # V of the braking steps after a coasting burst
    robust_z: float = 1.0  # while the pump speed is uncertain, score plans at the estimate -+ z sd (0: off)
    robust_sd: float = 2.0  # rad/s: pump-speed sd above which a plant is scored robustly
    robust_jump_z: float = 1.0  # the spread is also at least this times the recent jump of the estimate (0: off)
    robust_jump_decay: float = 0.5  # per decision: the memory of the estimate's last jump
    robust_still_share: float = 0.1  # until the motor covers this share of the step, spread >= half the box
    robust_known_spread: float = 0.0  # rad/s: a known pump speed's first moves scored robust to -+ this (0: off)
    robust_box_margin: float | None = 0.0  # hypotheses within the pump-speed box widened by this share (None: anywhere)
    model_substeps: int | None = None  # RK4 sub-steps of the prediction model (None: the env's)
    settled_ramp_steps: tuple[int, ...] = (2, 4, 8, 15)  # target ramps of the settled set [steps]
    settled_pulse_min: float = 1.1  # V: one-step pulses of the settled set from this amplitude
    fine_band: float = 0.5  # rad/s: within this of the reference, with the plate at rest, search doublets (0: never)
    doublet_amplitudes: tuple[float, ...] = (1.6, 2.0, 2.6, 3.4)  # V beyond the hold, first step
    doublet_ratios: tuple[float, ...] = (0.8, 0.95, 1.1)  # counter-pulse / pulse
    peak_overshoot_weight: float = 2000.0  # per rad/s by which a plan raises the episode's overshoot peak
    peak_tolerance: float = 0.005  # share of |reference|: overshoot up to this is free of the peak term


#: Per-variant departures from :class:`MPCConfig`'s defaults (chosen on the design plants, docs/MPC.md):
#: the oracle takes a heavier peak term, and scores its first moves (before the motor has covered a tenth
#: of the step) robust to a -+25 rad/s pump-speed error it does not have: the cost's short horizon
#: otherwise buys fast, ringing rises (design plants: ITAE 0.0226 -> 0.0214, worst overshoot 5.2 -> 3.4 %).
VARIANT_TUNING: dict[str, dict[str, Any]] = {"oracle": {"peak_overshoot_weight": 3000.0, "robust_known_spread": 25.0}}


def default_tuning(variant: str) -> MPCConfig:
    """The default :class:`MPCConfig` of a variant (``MPCConfig()`` plus :data:`VARIANT_TUNING`)."""
    return MPCConfig(**VARIANT_TUNING.get(variant, {}))


class SampledMPC(BatchController):
    """Sampled receding-horizon control over families of candidate plans, behind the controller protocol.

    ``predict`` and ``reset`` are :class:`hydro_gym.controllers.BatchController`'s (``N`` plants at once, one
    row of memory each); the law is :meth:`voltage`, one decision per step.

    **The oracle hook.** ``set_plants(pump_speed, bulk_modulus)`` (arrays of shape ``(N,)``, rad/s
    and Pa) hands the controller the true plants of the current episodes; the report calls it
    after each reset, for every variant. Only the ``oracle`` variant uses it; the others ignore it.

    A plan is a sequence over the horizon of steps, each either an open-loop voltage or the
    in-rollout angle law ``E = E_hold(x) + g (theta* - theta + T_d (dtheta*/dt - w_sw))`` plus
    the target rate fed forward and a Coulomb compensation (clipped to the drive voltage), where
    ``E_hold`` is the centre of the swashplate's stick band at the predicted state. The candidate
    families are: the warm start (the previous best plan shifted by one step); holding; the law
    towards the angle that gives the reference speed, at two gains; target ramps (some
    overshooting); flat speed trajectories (quintic speed profiles whose angle comes from
    inverting eqs 29-30, see :meth:`_flat_offsets`); full-stroke bursts followed by braking steps
    and the law; and one- and two-step breakaway pulses of graded amplitude followed by holding,
    which move the sticking swashplate by the small amounts that fix the last fraction of a
    rad/s. The cost is the ITAE-like time-weighted sum over the horizon of ``|e|`` plus extra
    overshoot, terminal terms for the steady speed error that the final angle implies and for the
    still-ringing pressure/inertia mode, the final swashplate speed and a small action-change
    penalty. The estimates (a :class:`KernelIdentifier`, :attr:`ident`) are published by
    :meth:`estimate` (pump speed, bulk modulus, load and their spread).

    Args:
        cfg: the env configuration (voltage limit, period, sub-steps, base plant, box).
        variant: ``"adaptive"``, ``"oracle"`` or ``"nominal"``.
        seed: unused (the candidate sets are deterministic); kept for the factories' ``make(cfg, seed)``.
        tuning: an :class:`MPCConfig`.
    """

    def __init__(
        self, cfg: TaskConfig, variant: str = "adaptive", seed: int = 0, tuning: MPCConfig | None = None
    ) -> None:
        if variant not in VARIANTS:
            raise ValueError(f"variant must be one of {VARIANTS}, got {variant!r}")
        self.cfg = cfg
        self.variant = variant
        self.seed = seed
        self.tuning = default_tuning(variant) if tuning is None else tuning
        self.v_max = self.max_voltage = self.cfg.max_voltage
        self.dt = self.cfg.dt
        # the prediction model's RK4 sub-steps per control step (the env's unless the tuning says)
        self.substeps = self.tuning.model_substeps or self.cfg.substeps
        base = self.cfg.base_params
        if variant == "adaptive":
            self.ident = KernelIdentifier(self.cfg, 1)
        else:
            # oracle: the true plant arrives by set_plants; nominal: the base plant, nothing learned
            free = (False, False, variant == "oracle")
            self.ident = KernelIdentifier(self.cfg, 1, free, base.pump_speed_rad_s, base.bulk_modulus_pa)
        self._build_templates()
        self._alloc(1)

    # ------------------------------------------------------------------ memory
    def _alloc(self, n: int) -> None:
        self.n = n
        self.ident.resize(n)
        h = self.tuning.horizon
        self.n_decisions = np.zeros(n, dtype=np.int64)
        self.prev_x = np.zeros((n, State.SIZE))
        self.has_prev = np.zeros(n, dtype=bool)
        self.plan_kind = np.full((n, h), _LAW, dtype=np.int8)
        self.plan_v = np.zeros((n, h))
        self.plan_gain = np.zeros((n, h))
        self.plan_off = np.zeros((n, h))
        self.has_plan = np.zeros(n, dtype=bool)
        self.last_ref = np.full(n, np.nan)
        self.since_change = np.zeros(n)
        self.direction = np.zeros(n)
        self.peak_over = np.zeros(n)
        self.peak_free = np.zeros(n)
        self.pump_jump = np.zeros(n)
        self.w_at_change = np.zeros(n)
        self.still = np.zeros(n, dtype=bool)
        self.decision_seconds: list[float] = []

    def _resize(self, n: int) -> None:
        self._alloc(n)

    def estimate(self) -> PlantEstimate:
        """The identifier's estimate (the oracle's: the true plant it was told, and the identified load)."""
        return self.ident.estimate()

    def set_plants(self, pump_speed: npt.ArrayLike, bulk_modulus: npt.ArrayLike) -> None:
        """The true pump speeds [rad/s] and bulk moduli [Pa] of the current episodes (used by ``oracle`` only)."""
        if self.variant != "oracle":
            return
        pump = np.asarray(pump_speed, dtype=np.float64).reshape(-1)
        beta = np.asarray(bulk_modulus, dtype=np.float64).reshape(-1)
        if pump.size != self.n:
            self._alloc(pump.size)
        self.ident.set(pump, beta)

    # ------------------------------------------------------------------ candidates
    def _build_templates(self) -> None:
        """The fixed part of the candidate sets, as per-step arrays over the horizon.

        Two sets: the *transient* set (``t_*``), searched while the motor is away from its
        reference or the swashplate moves, and the smaller *settled* set (``s_*``), searched
        within ``fine_band`` of the reference with the plate at rest (most decisions of an
        episode; what it lacks, the transient families, is never chosen there).
        ``flag`` marks what is filled in per decision: +1/-1 a full-stroke step towards/away from
        the reference, 2 a pulse relative to the current holding voltage (its offset in ``v``),
        3 a flat trajectory (:meth:`_flat_offsets`), 4 a level signed towards the reference.
        The law's target angle is ``theta_ref + off * sgn + frm * (theta_now - theta_ref)``: ``off`` an
        offset signed towards the reference, ``frm`` the share of the way still to go on a ramp.
        """
        t = self.tuning
        h = t.horizon
        zeros = [0.0] * h
        g0 = t.law_gains[-1]

        class _Set:
            def __init__(self) -> None:
                self.rows: list[tuple[list[int], list[float], list[float], list[int], list[float], list[float]]] = []

            def add(self, kind, v, gain, flag, off, frm) -> None:  # type: ignore[no-untyped-def]
                self.rows.append((kind, v, gain, flag, off, frm))

            def ramps(self, steps: tuple[int, ...]) -> None:
                # the law along a ramp of the target angle from where the plate is to the reference
                # angle in m steps: the flow rises no faster than the motor can follow, so its friction
                # does not catch it (a stick-slip cycle) and the pressure/inertia mode is not excited
                for g in t.law_gains:
                    for m in steps:
                        frac = [max(0.0, 1.0 - (k + 1) / m) for k in range(h)]
                        self.add([_LAW] * h, zeros, [g] * h, [0] * h, zeros, frac)

            def pulse(self, a: float, width: int) -> None:
                for s in (1.0, -1.0):
                    k = [_OPEN] * width + [_LAW] * (h - width)
                    v = [s * a] * width + [0.0] * (h - width)
                    self.add(k, v, zeros, [2] * width + [0] * (h - width), zeros, zeros)

            def arrays(self) -> tuple[np.ndarray, ...]:
                cols = list(zip(*self.rows, strict=True))
                dtypes = (np.int8, np.float64, np.float64, np.int8, np.float64, np.float64)
                return tuple(np.array(c, dtype=d) for c, d in zip(cols, dtypes, strict=True))

        tr, st = _Set(), _Set()
        for c in (tr, st):
            # holding, and the angle law at each gain
            c.add([_LAW] * h, zeros, zeros, [0] * h, zeros, zeros)
            for g in t.law_gains:
                c.add([_LAW] * h, zeros, [g] * h, [0] * h, zeros, zeros)
        tr.ramps(t.ramp_steps)
        st.ramps(t.settled_ramp_steps)
        # ramps that overshoot the reference angle by d for m more steps, then settle on it
        for d in t.ramp_overshoot:
            for m in t.ramp_overshoot_steps:
                frac = [max(0.0, 1.0 - (k + 1) / m) for k in range(h)]
                bump = [d if m <= k < 2 * m else (d * (k + 1) / m if k < m else 0.0) for k in range(h)]
                tr.add([_LAW] * h, zeros, [g0] * h, [0] * h, bump, frac)
        # posicast (zero-vibration) steps of the target angle: a share a of the way at once, the rest
        # m steps later; with m half a period of the pressure/inertia mode, the second half of the
        # flow step cancels the ringing the first one started
        for a in t.posicast_shares:
            for m in t.posicast_steps:
                frac = [(1.0 - a) if k < m else 0.0 for k in range(h)]
                tr.add([_LAW] * h, zeros, [g0] * h, [0] * h, zeros, frac)
        # flat speed trajectories (filled in per decision by _flat_offsets): flag 3
        for _ in range(len(t.flat_rise_s) * len(t.flat_lead_s)):
            tr.add([_LAW] * h, zeros, [g0] * h, [3] * h, zeros, zeros)
        # full-stroke bursts toward the reference, braking steps, then the law
        for n in t.bang_steps:
            for brake in t.brake_steps:
                m = n + brake
                k = [_OPEN] * m + [_LAW] * (h - m)
                f = [1] * n + [-1] * brake + [0] * (h - m)
                tr.add(k, zeros, [0.0] * m + [g0] * (h - m), f, zeros, zeros)
        # bursts of a given level toward the reference, braking steps, then holding (the plate coasts
        # to rest wherever friction stops it): flag 4 = the level signed toward the reference
        for lvl in t.coast_levels:
            for n in t.coast_steps:
                for brake in t.brake_steps:
                    m = n + brake
                    k = [_OPEN] * m + [_LAW] * (h - m)
                    f = [4] * m + [0] * (h - m)
                    vv = [lvl] * n + [-t.coast_brake_level] * brake + [0.0] * (h - m)
                    tr.add(k, vv, zeros, f, zeros, zeros)
        # breakaway pulses of one and two steps, both signs, then holding; the settled set keeps
        # those that move a plate at rest (a one-step pulse below about 1.5 V, through the 7 ms
        # armature lag, does not)
        for a in t.pulse_amplitudes:
            tr.pulse(a, 1)
            if a <= t.two_step_pulse_max:
                tr.pulse(a, 2)
            if a >= t.settled_pulse_min:
                st.pulse(a, 1)
            if t.settled_pulse_min / 2.0 <= a <= t.two_step_pulse_max:
                st.pulse(a, 2)
        # near the set value, doublets: a breakaway pulse and a counter-pulse one step later, which
        # stop the plate after a much smaller move than a single pulse (whose smallest move is worth
        # about 0.15 rad/s of motor speed; doublets reach a few mrad/s)
        for a in t.doublet_amplitudes:
            for ratio in t.doublet_ratios:
                for sgn in (1.0, -1.0):
                    st.add(
                        [_OPEN, _OPEN] + [_LAW] * (h - 2),
                        [sgn * a, -sgn * a * ratio] + [0.0] * (h - 2),
                        zeros,
                        [2, 2] + [0] * (h - 2),
                        zeros,
                        zeros,
                    )
        if len(st.rows) > len(tr.rows):
            raise ValueError(
                f"the settled candidate set ({len(st.rows)}) must not exceed the transient one ({len(tr.rows)})"
            )
        self.t_kind, self.t_v, self.t_gain, self.t_flag, self.t_off, self.t_from = tr.arrays()
        self.s_kind, self.s_v, self.s_gain, self.s_flag, self.s_off, self.s_from = st.arrays()
        self.flat_idx = np.flatnonzero(self.t_flag[:, 0] == 3)
        self.t_flag[self.t_flag == 3] = 0
        # the settled set padded to the transient set's size with holding rows, for mixed batches
        pad = len(tr.rows) - len(st.rows)
        hold_row = tuple(a[:1] for a in (self.s_kind, self.s_v, self.s_gain, self.s_flag, self.s_off, self.s_from))
        self.p_kind, self.p_v, self.p_gain, self.p_flag, self.p_off, self.p_from = (
            np.concatenate([a, np.repeat(r, pad, axis=0)])
            for a, r in zip(
                (self.s_kind, self.s_v, self.s_gain, self.s_flag, self.s_off, self.s_from), hold_row, strict=True
            )
        )
        self.n_settled_cand = self.s_kind.shape[0] + 1
        self.n_cand = self.t_kind.shape[0] + 1  # + the warm start

    def _flat_offsets(
        self, x: FloatArray, rows: FloatArray, ref: FloatArray, load: FloatArray, th_ref: FloatArray
    ) -> FloatArray:
        """Target-angle offsets (n, n_flat, h) that make the motor follow smooth speed trajectories.

        The motor speed is a flat output of eqs (29)-(30) with the swashplate angle as input: for a
        speed trajectory w*(t) (a quintic from the present speed and acceleration to the reference,
        at rest at the end, over a rise time T), eq (30) gives the pressure it needs, P* = (Jm w*' +
        Bm w* + Tmc sgn(w*) + T_L) / Dm, and eq (29) the flow, Q* = Dm w* + Ct P* + (Vt / beta) P*';
        the angle is arctan(Q* / Kp). The plan tracks that angle (led by the swashplate's lag); the
        rollout, not this inversion, decides how good it is.
        """
        t = self.tuning
        h = t.horizon
        w0 = x[:, State.MOTOR_SPEED]
        jm, dm, bm, tmc = rows[:, P.JM], rows[:, P.DM], rows[:, P.BM], rows[:, P.TMC]
        moving = w0 != 0.0
        a0 = np.where(moving, (dm * x[:, State.PRESSURE] - bm * w0 - tmc * np.sign(w0) - load) / jm, 0.0)
        # every (rise time, lead) pair at once: arrays (n, pairs, h)
        rise = np.repeat(np.asarray(t.flat_rise_s, dtype=np.float64), len(t.flat_lead_s))[None, :, None]
        lead = np.tile(np.asarray(t.flat_lead_s, dtype=np.float64), len(t.flat_rise_s))[None, :, None]
        tt = (np.arange(h) + 1.0)[None, None, :] * self.dt + lead
        s = np.clip(tt / rise, 0.0, 1.0)
        dw = (ref - w0)[:, None, None]
        # quintic blend with w(0) = w0, w'(0) = a0, w''(0) = 0 and rest at the reference at T
        a0t = a0[:, None, None] * rise
        c3 = 10.0 * dw - 6.0 * a0t
        c4 = -15.0 * dw + 8.0 * a0t
        c5 = 6.0 * dw - 3.0 * a0t
        ws = w0[:, None, None] + a0t * s + c3 * s**3 + c4 * s**4 + c5 * s**5
        d1 = (a0t + 3 * c3 * s**2 + 4 * c4 * s**3 + 5 * c5 * s**4) / rise
        d2 = (6 * c3 * s + 12 * c4 * s**2 + 20 * c5 * s**3) / rise**2
        done = s >= 1.0
        d1 = np.where(done, 0.0, d1)
        d2 = np.where(done, 0.0, d2)
        col = (slice(None), None, None)
        sg = np.sign(np.where(ws != 0.0, ws, ref[col]))
        pr = (jm[col] * d1 + bm[col] * ws + tmc[col] * sg + load[col]) / dm[col]
        dpr = (jm[col] * d2 + bm[col] * d1) / dm[col]
        q = dm[col] * ws + rows[:, P.CT][col] * pr + (rows[:, P.VT] / rows[:, P.BETA])[col] * dpr
        th = np.arctan(q / rows[:, P.KFLOW][col])
        th = np.clip(th, -rows[:, P.THETA_MAX][col], rows[:, P.THETA_MAX][col])
        out = th - th_ref[col]
        return out

    # ------------------------------------------------------------------ protocol
    def _forget(self, mask: npt.NDArray[np.bool_] | None) -> None:
        """Forget the memory of all plants (None), or of the new episodes in ``mask``.

        A new episode keeps the oracle's plant (it came by :meth:`set_plants`, called after the reset of
        every plant, before the episodes' first step); a reset of all plants forgets it too.
        """
        m = np.ones(self.n, dtype=bool) if mask is None else mask
        if mask is not None and self.variant == "oracle":
            keep = self.ident.theta[:, :2].copy()
            self.ident.reset(m)
            self.ident.theta[:, :2] = keep
        else:
            self.ident.reset(m)
        self.has_prev[m] = False
        self.has_plan[m] = False
        self.last_ref[m] = np.nan
        self.n_decisions[m] = 0
        self.pump_jump[m] = 0.0

    def voltage(self, signals: Mapping[str, FloatArray]) -> FloatArray:
        """The first voltage [V] of each plant's best plan (one decision, timed in :attr:`decision_seconds`)."""
        t0 = time.perf_counter()
        volts = self._decide(signals)
        self.decision_seconds.append(time.perf_counter() - t0)
        return volts

    # ------------------------------------------------------------------ the decision
    def _decide(self, sig: Mapping[str, FloatArray]) -> FloatArray:
        """One decision: observe, choose the candidate set, assemble the plans, score them, commit to the best."""
        x, ref, v_prev = self._observe(sig)
        target = self._target(x, ref)
        settled, templates = self._choose(x, ref)
        plans = self._assemble(x, ref, target, settled, templates)
        cost, first = self._score_plans(x, ref, v_prev, target, settled, plans)
        return self._commit(plans, cost, first)

    def _observe(self, sig: Mapping[str, FloatArray]) -> tuple[FloatArray, FloatArray, FloatArray]:
        """Update the identifier and the episode bookkeeping from the new observation; the state, set value and
        the voltage applied last step."""
        x = observed_state(sig)
        ref = sig["reference"]
        v_prev = sig["prev_action"] * self.v_max
        pump_before = self.ident.theta[:, 0].copy()
        self.ident.update(self.prev_x, v_prev, x, self.has_prev)
        # how far the pump-speed estimate still jumps (decaying memory): an early linearised update can
        # be confident and wrong, so the robust spread is at least the recent jump
        jump = np.where(self.has_prev, np.abs(self.ident.theta[:, 0] - pump_before), 0.0)
        self.pump_jump = np.maximum(jump, self.tuning.robust_jump_decay * self.pump_jump)
        self.prev_x[:] = x
        self.has_prev[:] = True
        # a reference change invalidates the plan
        changed = ~np.isclose(ref, self.last_ref, rtol=0.0, atol=1e-6)
        self.has_plan &= ~changed
        self.since_change = np.where(changed, 0.0, self.since_change + self.dt)
        # overshoot is motion beyond the reference in the direction of the last change (as the env scores it)
        self.direction = np.where(changed, np.sign(ref - x[:, State.MOTOR_SPEED]), self.direction)
        self.w_at_change = np.where(changed, x[:, State.MOTOR_SPEED], self.w_at_change)
        # the motor has not yet covered this share of the step: its flow gain is not observed yet
        step = np.abs(ref - self.w_at_change)
        self.still = np.abs(x[:, State.MOTOR_SPEED] - self.w_at_change) < self.tuning.robust_still_share * step
        self.last_ref = ref.copy()
        # the overshoot peak since the last reference change, as observed
        over_now = np.maximum(-self.direction * (ref - x[:, State.MOTOR_SPEED]), 0.0)
        self.peak_over = np.where(changed, over_now, np.maximum(self.peak_over, over_now))
        # overshoot below this is free of the peak term (it would bias the settled error to one side)
        self.peak_free = np.maximum(self.peak_over, self.tuning.peak_tolerance * np.abs(ref))
        return x, ref, v_prev

    def _target(self, x: FloatArray, ref: FloatArray) -> dict[str, FloatArray]:
        """The estimated plant's rows and load, its operating point at the set value, the holding voltage now and
        the direction toward the set value."""
        rows_n = self.ident.rows()
        load = self.ident.theta[:, 2]
        x_ref, _ = operating_point(rows_n, ref, load)
        th_ref = x_ref[:, State.SWASH_ANGLE]
        toward = np.where(th_ref >= x[:, State.SWASH_ANGLE], 1.0, -1.0)
        toward = np.where(np.abs(ref - x[:, State.MOTOR_SPEED]) > 1.0, np.sign(ref - x[:, State.MOTOR_SPEED]), toward)
        toward[toward == 0.0] = 1.0
        return {
            "rows": rows_n,
            "load": load,
            "x_ref": x_ref,
            "th_ref": th_ref,
            "e_hold": _holding_voltage(x, rows_n),
            "toward": toward,
        }

    def _choose(self, x: FloatArray, ref: FloatArray) -> tuple[npt.NDArray[np.bool_], tuple[Any, ...]]:
        """Which plants are settled, and the template arrays (kind, v, gain, flag, off, from) they search.

        Settled plants (within ``fine_band`` of the reference, the plate at rest) search the settled set; a batch
        of settled plants only (most decisions) rolls that smaller set out alone.
        """
        settled = (np.abs(ref - x[:, State.MOTOR_SPEED]) < self.tuning.fine_band) & (x[:, State.SWASH_SPEED] == 0.0)
        if settled.all():
            return settled, (self.s_kind, self.s_v, self.s_gain, self.s_flag, self.s_off, self.s_from)
        sm = settled[:, None, None]
        return settled, tuple(
            np.where(sm, p, q)
            for p, q in zip(
                (self.p_kind, self.p_v, self.p_gain, self.p_flag, self.p_off, self.p_from),
                (self.t_kind, self.t_v, self.t_gain, self.t_flag, self.t_off, self.t_from),
                strict=True,
            )
        )

    def _assemble(
        self,
        x: FloatArray,
        ref: FloatArray,
        target: dict[str, FloatArray],
        settled: npt.NDArray[np.bool_],
        templates: tuple[Any, ...],
    ) -> Plans:
        """Per-plant candidate plans ``(n * k_c, h)`` (kind, v, gain, off): the templates, then the warm start last."""
        n, h = x.shape[0], self.tuning.horizon
        all_settled = bool(settled.all())
        k_c = self.n_settled_cand if all_settled else self.n_cand
        tk, tv, tg, flag, to, tfr = templates
        toward, th_ref = target["toward"], target["th_ref"]
        kind = np.empty((n, k_c, h), dtype=np.int8)
        v = np.empty((n, k_c, h))
        gain = np.empty((n, k_c, h))
        off = np.empty((n, k_c, h))
        kind[:, :-1] = tk
        gain[:, :-1] = tg
        to_go = (x[:, State.SWASH_ANGLE] - th_ref)[:, None, None]
        off[:, :-1] = to * toward[:, None, None] + tfr * to_go
        if not all_settled:
            flat = self._flat_offsets(x, target["rows"], ref, target["load"], th_ref)
            off[:, self.flat_idx] = np.where(settled[:, None, None], off[:, self.flat_idx], flat)
        v[:, :-1] = np.where(
            flag == 1,
            toward[:, None, None] * self.v_max,
            np.where(
                flag == -1,
                -toward[:, None, None] * self.v_max,
                np.where(
                    flag == 2,
                    target["e_hold"][:, None, None] + tv,
                    np.where(flag == 4, toward[:, None, None] * tv, 0.0),
                ),
            ),
        )
        # warm start: the previous best plan shifted by one step (or holding)
        wk = np.roll(self.plan_kind, -1, axis=1)
        wv = np.roll(self.plan_v, -1, axis=1)
        wg = np.roll(self.plan_gain, -1, axis=1)
        wk[:, -1], wv[:, -1], wg[:, -1] = _LAW, 0.0, wg[:, -2]
        no = ~self.has_plan
        wk[no], wv[no], wg[no] = _LAW, 0.0, 0.0
        kind[:, -1], v[:, -1], gain[:, -1] = wk, wv, wg
        wo = np.roll(self.plan_off, -1, axis=1)
        wo[:, -1] = 0.0
        wo[no] = 0.0
        off[:, -1] = wo
        return kind.reshape(n * k_c, h), v.reshape(n * k_c, h), gain.reshape(n * k_c, h), off.reshape(n * k_c, h)

    def _score_plans(
        self,
        x: FloatArray,
        ref: FloatArray,
        v_prev: FloatArray,
        target: dict[str, FloatArray],
        settled: npt.NDArray[np.bool_],
        plans: Plans,
    ) -> tuple[FloatArray, FloatArray]:
        """Cost ``(n, k_c)`` and first voltage ``(n * k_c,)`` of every plan: every (plant, candidate) row in one
        compiled call, on the estimate, or robustly on the estimate -+ the pump speed's spread."""
        t = self.tuning
        n, h = x.shape[0], t.horizon
        k_c = plans[0].shape[0] // n
        ctx = (
            x,
            target["rows"],
            target["th_ref"],
            target["x_ref"][:, State.PRESSURE].copy(),
            ref,
            target["load"],
            v_prev,
            self.since_change,
            self.direction,
            self.peak_free,
            # the steady error after the horizon: settled plants weigh it more (it is all that is left)
            np.where(
                settled,
                t.settled_terminal_weight_steps,
                np.where(
                    self.since_change < t.terminal_window_s, t.terminal_weight_steps, t.late_terminal_weight_steps
                ),
            ),
        )
        hyp = self._hypotheses()
        if hyp is None:
            cost, first = self._score(ctx, *plans, per_plant=k_c)
            return cost.reshape(n, k_c), first
        # robust scoring while the pump speed is still uncertain: every plan is rolled out on the
        # estimate and on the estimate -+ z sd of the pump speed (the same law and targets: the
        # plan is what the controller believes), and scored by its worst case
        n_h = hyp.shape[1]
        ctx_h = tuple(np.repeat(c, n_h, axis=0) for c in ctx)
        ctx_h = (ctx_h[0], hyp.reshape(n * n_h, -1)) + ctx_h[2:]

        def rep(a: Any) -> Any:
            return np.repeat(a.reshape(n, 1, k_c, h), n_h, axis=1).reshape(n * n_h * k_c, h)

        kind_h, v_h, gain_h, off_h = (rep(a) for a in plans)
        cost_h, first_h = self._score(ctx_h, kind_h, v_h, gain_h, off_h, per_plant=k_c)
        return cost_h.reshape(n, n_h, k_c).max(axis=1), first_h.reshape(n, n_h, k_c)[:, 0].reshape(n * k_c)

    def _commit(self, plans: Plans, cost: FloatArray, first: FloatArray) -> FloatArray:
        """Keep each plant's best plan as the next warm start, and return its first voltage [V]."""
        n, k_c = cost.shape
        best = np.argmin(cost, axis=1)
        sel = np.arange(n) * k_c + best
        pk, pv, pg, po = (a[sel] for a in plans)
        # keep the structure of the best plan (its feedback law), not its voltages
        self.plan_kind, self.plan_v, self.plan_gain, self.plan_off = pk.copy(), pv.copy(), pg.copy(), po.copy()
        self.has_plan[:] = True
        self.n_decisions += 1
        self.last_choice = best
        self.last_cost = cost
        return np.clip(first[sel], -self.v_max, self.v_max)

    def _hypotheses(self) -> FloatArray | None:
        """Kernel rows (n, 3, cols) of the estimate and the estimate -+ z sd of the pump speed, or None.

        None when no plant's pump-speed sd exceeds ``robust_sd`` (rad/s) or robust scoring is off.
        """
        t = self.tuning
        if not self.ident.free[0]:
            # a known pump speed (oracle, nominal): robust first moves only if the tuning asks for them
            if t.robust_known_spread <= 0.0 or not np.any(self.still):
                return None
            spread = np.where(self.still, t.robust_known_spread, 0.0)
            sd = np.zeros(self.n)
        elif t.robust_z <= 0.0:
            return None
        else:
            sd = np.sqrt(np.maximum(self.ident.cov[:, 0, 0], 0.0))
            spread = np.maximum(t.robust_z * sd, t.robust_jump_z * self.pump_jump)
        if t.robust_still_share > 0.0 and self.ident.free[0]:
            # before the motor moves, the pressure only shows bulk modulus x pump speed: the pump-speed
            # estimate is a guess along that ridge however small its sd, so the spread is half the box
            b_lo, b_hi = self.cfg.pump_speed_range
            early = self.still & (sd > 0.5 * t.robust_sd)
            spread = np.where(early, np.maximum(spread, 0.5 * (b_hi - b_lo)), spread)
        uncertain = (spread > t.robust_sd) | (sd > t.robust_sd)
        if not np.any(uncertain):
            return None
        th = np.repeat(self.ident.theta[:, None, :], 3, axis=1)
        dz = np.where(uncertain, spread, 0.0)
        th[:, 1, 0] -= dz
        th[:, 2, 0] += dz
        lo, hi = self.ident._LO[0], self.ident._HI[0]
        if t.robust_box_margin is not None:
            # the hypotheses stay within the env's randomisation box (widened by the margin): the prior's
            # sd of a box width would otherwise make the first moves robust to pump speeds far outside it
            b_lo, b_hi = self.cfg.pump_speed_range
            m = t.robust_box_margin * (b_hi - b_lo)
            lo, hi = max(lo, b_lo - m), min(hi, b_hi + m)
        th[:, :, 0] = np.clip(th[:, :, 0], lo, hi)
        return self.ident.rows(th.reshape(-1, 3)).reshape(self.n, 3, -1)

    def _score(
        self,
        ctx: tuple[FloatArray, ...],
        kind: npt.NDArray[np.int8],
        v: FloatArray,
        gain: FloatArray,
        off: FloatArray,
        per_plant: int,
    ) -> tuple[FloatArray, FloatArray]:
        """Cost and first voltage of each plan row (``per_plant`` consecutive rows per plant)."""
        x, rows_n, th_ref, p_ref, ref, load, v_prev, since, direction, peak_free, term_steps = ctx
        t = self.tuning
        nb = kind.shape[0]
        cost = np.empty(nb)
        first = np.empty(nb)
        weights = np.array(
            [
                t.time_weight_floor_s,
                t.overshoot_weight,
                t.action_change_weight,
                t.swash_speed_weight,
                t.friction_comp_rad,
                t.law_damping_s,
                t.terminal_ring_steps,
                t.overshoot_sq_weight,
                t.peak_overshoot_weight,
            ]
        )
        _rollout_kernel(
            x,
            rows_n,
            np.ascontiguousarray(kind),
            np.ascontiguousarray(v),
            np.ascontiguousarray(gain),
            np.ascontiguousarray(off),
            th_ref,
            p_ref,
            ref,
            load,
            since,
            direction,
            v_prev,
            peak_free,
            term_steps,
            weights,
            self.v_max,
            self.dt,
            self.substeps,
            per_plant,
            cost,
            first,
        )
        return cost, first


def _variant_factory(variant: str):
    def factory(cfg: TaskConfig, seed: int = 0, tuning: MPCConfig | None = None) -> SampledMPC:
        return SampledMPC(cfg, variant=variant, seed=seed, tuning=tuning)

    factory.__name__ = f"mpc_{variant}"
    factory.__doc__ = f"A :class:`SampledMPC` of the ``{variant}`` variant built for the env configuration ``cfg``."
    return factory


mpc_adaptive = _variant_factory("adaptive")
mpc_oracle = _variant_factory("oracle")
mpc_nominal = _variant_factory("nominal")
