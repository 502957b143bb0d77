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
compiled call, :func:`baselines.mpc_cost.rollout_cost`), scores them, applies the first action of the
best and keeps the plan as the warm start of the next decision. See ``docs/MPC.md`` for the design and
the numbers.

The parts: :mod:`baselines.identifier` (the online estimate), :mod:`baselines.mpc_tuning` (the tuning),
:mod:`baselines.mpc_candidates` (the candidate sets), :mod:`baselines.mpc_cost` (the compiled cost kernel);
this module is the controller.
"""

from __future__ import annotations

import time
from collections.abc import Callable, Mapping, Sequence
from typing import Any

import numpy as np
import numpy.typing as npt

from baselines.estimator import StateEstimator
from baselines.identifier import KernelIdentifier
from baselines.mpc_candidates import candidate_sets, flat_offsets, preview_flat_offsets, reference_angles
from baselines.mpc_cost import LAW as _LAW
from baselines.mpc_cost import LAW_LEAD as _LAW_LEAD
from baselines.mpc_cost import holding_voltage_at as _holding_voltage
from baselines.mpc_cost import law_voltage as _law_voltage
from baselines.mpc_cost import rollout_cost as _rollout_kernel
from baselines.mpc_tuning import MPCConfig, default_tuning
from hydro_gym.controllers import BatchController, PlantEstimate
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
        # between the sensors and the identifier: filters declared noise, predicts through the delays it is
        # told of and those it finds (the identity on an ideal drive: baselines.estimator)
        self.estimator = StateEstimator(self.cfg, 1)
        if self.estimator.filtering:
            self.ident.noise = self.estimator.identifier_noise(self.ident.noise)
        # declared sensor noise: settled plants hold one voltage between searches (see _noise_hold)
        self.noise_hold = self.estimator.filtering and self.tuning.noise_hold
        self.speed_sd = float(np.sqrt(self.estimator.r_var[State.MOTOR_SPEED]))
        self._build_templates()
        self._alloc(1)

    # ------------------------------------------------------------------ memory
    def _alloc(self, n: int) -> None:
        self.n = n
        self.ident.resize(n)
        self.estimator.resize(n)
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
        self.once_settled = np.zeros(n, dtype=bool)
        self.approached = np.zeros(n, dtype=bool)
        self.w_at_change = np.zeros(n)
        self.still = np.zeros(n, dtype=bool)
        # the last search held a settled plant (for lazy decisions): how many searches skipped since, and where
        self.held = np.zeros(n, dtype=bool)
        self.skips = np.zeros(n, dtype=np.int64)
        self.w_search = np.zeros(n)
        self.ref_search = np.full(n, np.nan)
        self.th_search = np.zeros(n)
        self.moving: npt.NDArray[np.bool_] | None = None  # plants whose known reference moves (this decision)
        # holding under declared noise: held plants, their voltage and set value, the raw speeds measured since
        self.frozen = np.zeros(n, dtype=bool)
        self.v_frozen = np.zeros(n)
        self.ref_frozen = np.full(n, np.nan)
        self.w_mean = np.zeros(n)
        self.w_count = np.zeros(n)
        self.calm_count = np.zeros(n, dtype=np.int64)
        self.decision_seconds: list[float] = []
        self._clear_references()

    def _clear_references(self) -> None:
        self.refs: list[Callable[[float], float] | None] = [None] * self.n
        self.preview = np.zeros(self.n, dtype=bool)
        self._ref_cache: list[FloatArray] = [np.empty(0) for _ in range(self.n)]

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

    def set_references(self, refs: Sequence[Callable[[float], float] | None]) -> None:
        """The reference profiles of the current episodes: per plant a callable of the episode time [s] -> rad/s.

        With a profile, each decision scores the plans against the reference's future over the horizon (at
        the episode clock this controller keeps: decisions since the plant's reset) and aims the in-plan law
        at the angle that makes the motor follow it; ``None`` for a plant plans for a constant set value,
        as without this call. Kept across ``episode_start``; a reset of every plant forgets it.
        """
        refs = list(refs)
        for i, r in enumerate(refs):
            if r is not None and not callable(r):
                raise TypeError(f"refs[{i}]: a reference profile must be a callable of time or None, got {r!r}")
        if len(refs) != self.n:
            self._alloc(len(refs))
        self.refs = refs
        self.preview = np.array([r is not None for r in refs], dtype=bool)
        self._ref_cache = [np.empty(0) for _ in refs]

    def _profile_samples(self, q: int, first: int, count: int) -> FloatArray:
        """Plant ``q``'s reference at the ticks ``first .. first + count - 1`` of its episode (cached)."""
        cache = self._ref_cache[q]
        if cache.size < first + count:
            fn = self.refs[q]
            assert fn is not None
            k = np.arange(cache.size, first + count + 400)
            cache = np.concatenate([cache, np.array([float(fn(float(t))) for t in k * self.dt])])
            self._ref_cache[q] = cache
        return cache[first : first + count]

    # ------------------------------------------------------------------ candidates
    def _build_templates(self) -> None:
        """The candidate sets of the tuning (:func:`baselines.mpc_candidates.candidate_sets`), as attributes."""
        sets = candidate_sets(self.tuning)
        self.t_kind, self.t_v, self.t_gain, self.t_flag, self.t_off, self.t_from = sets.transient
        self.s_kind, self.s_v, self.s_gain, self.s_flag, self.s_off, self.s_from = sets.settled
        self.p_kind, self.p_v, self.p_gain, self.p_flag, self.p_off, self.p_from = sets.padded
        self.flat_idx = sets.flat_idx
        # a known moving reference: the law, ramp and flat plans again with a led Coulomb compensation, in the
        # rows of the families that aim at a fixed angle (see _assemble)
        fam = sets.families
        self.lead_src = np.concatenate([fam["law"], fam["ramp"], fam["flat"]])
        spare = np.concatenate([fam["overshoot_ramp"], fam["posicast"], fam["coast"]])
        if spare.size < self.lead_src.size:
            raise ValueError(f"the tuning leaves {spare.size} rows for the {self.lead_src.size} led plans")
        self.lead_dst = spare[: self.lead_src.size]
        self.n_settled_cand = self.s_kind.shape[0] + 1
        self.n_cand = self.t_kind.shape[0] + 1  # + the warm start

    def _flat_offsets(
        self, x: FloatArray, rows: FloatArray, ref: FloatArray, load: FloatArray, th_ref: FloatArray
    ) -> FloatArray:
        """Target-angle offsets (n, n_flat, h) of the flat speed trajectories (:func:`flat_offsets`)."""
        return flat_offsets(self.tuning, self.dt, x, rows, ref, load, th_ref)

    # ------------------------------------------------------------------ protocol
    def _forget(self, mask: npt.NDArray[np.bool_] | None) -> None:
        """Forget the memory of all plants (None), or of the new episodes in ``mask``.

        A new episode keeps the oracle's plant (it came by :meth:`set_plants`, called after the reset of
        every plant, before the episodes' first step); a reset of all plants forgets it too.
        """
        m = np.ones(self.n, dtype=bool) if mask is None else mask
        if mask is None:
            self._clear_references()
        if mask is not None and self.variant == "oracle":
            keep = self.ident.theta[:, :2].copy()
            self.ident.reset(m)
            self.ident.theta[:, :2] = keep
        else:
            self.ident.reset(m)
        self.estimator.reset(m)
        self.has_prev[m] = False
        self.has_plan[m] = False
        self.last_ref[m] = np.nan
        self.n_decisions[m] = 0
        self.pump_jump[m] = 0.0
        self.once_settled[m] = False
        self.approached[m] = False
        self.held[m] = False
        self.skips[m] = 0
        self.frozen[m] = False
        self.calm_count[m] = 0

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
        # settled once in this episode after an approach that showed the flow gain (as _choose says it: within
        # fine_band, the plate at rest; a ramp from rest starts "settled" before anything is identified)
        self.once_settled |= self.approached & self._at_rest_near(x, ref)
        self.moving = None
        future = self._future(ref) if self.preview.any() else None
        if self.noise_hold:
            x = self._noise_hold(x, ref, observed_state(sig)[:, State.MOTOR_SPEED])
            if self.frozen.all():
                self.n_decisions += 1
                return self.v_frozen.copy()
        lazy = self._lazy(x, ref)
        if lazy is not None:
            return np.where(self.frozen, self.v_frozen, lazy) if self.noise_hold else lazy
        target = self._target(x, ref, future)
        settled, templates = self._choose(x, ref)
        plans = self._assemble(x, ref, target, settled, templates)
        cost, first = self._score_plans(x, ref, v_prev, target, settled, plans)
        volts = self._commit(plans, cost, first)
        if self.noise_hold:
            volts = self._noise_enter(x, ref, target, volts)
        self.skips[:] = 0
        self.w_search = x[:, State.MOTOR_SPEED].copy()
        self.ref_search = ref.copy()
        self.th_search = target["th_ref"].copy()
        return volts

    def _noise_hold(self, x: FloatArray, ref: FloatArray, w_meas: FloatArray) -> FloatArray:
        """Declared sensor noise: keep holding the plants that hold, release those that drifted; the state to plan on.

        A held plant (:attr:`frozen`) applies one voltage (the centre of the swashplate's stick band when it began)
        and averages the raw speed measurements (over at most ``noise_drift_steps``, then exponentially): with the
        plate stuck the true speed is constant, so the mean of independent measurements (sd ``speed_sd / sqrt(k)``)
        sees an error the Kalman estimate's wander hides.
        It searches again when its set value changes, when its estimate leaves the set value by
        ``noise_break_band`` (a disturbance) or when the mean is off by ``noise_drift_z`` of its sd and at least
        ``noise_drift_floor``; a plant released by the mean plans on that mean speed in this decision.
        """
        t = self.tuning
        f = self.frozen
        # the running mean over the hold's first noise_drift_steps measurements, then an exponential one of that memory
        self.w_count = np.where(f, np.minimum(self.w_count + 1.0, t.noise_drift_steps), 0.0)
        k = np.maximum(self.w_count, 1.0)
        self.w_mean = np.where(f, self.w_mean + (w_meas - self.w_mean) / k, 0.0)
        mean = self.w_mean
        tol = np.maximum(t.noise_drift_floor, t.noise_drift_z * self.speed_sd / np.sqrt(k))
        drift = f & (np.abs(ref - mean) > tol)
        release = f & (
            (ref != self.ref_frozen) | (np.abs(ref - x[:, State.MOTOR_SPEED]) > t.noise_break_band) | self.preview
        )
        self.frozen = f & ~release & ~drift
        self.calm_count[release | drift] = 0
        if drift.any():
            x = x.copy()
            x[drift, State.MOTOR_SPEED] = mean[drift]
        return x

    def _noise_enter(
        self, x: FloatArray, ref: FloatArray, target: dict[str, FloatArray], volts: FloatArray
    ) -> FloatArray:
        """Declared sensor noise: the held plants' voltages in place of the search's, and which plants start to hold.

        A plant starts to hold after ``noise_hold_entry_steps`` decisions within ``noise_hold_band`` of its set value
        with the plate at rest (as estimated), when the plan just chosen does not open with a pulse: it holds the
        centre of the stick band at the estimated state from now on (see :meth:`_noise_hold`).
        """
        t = self.tuning
        swash_sd = np.sqrt(np.maximum(self.estimator.cov[:, State.SWASH_SPEED, State.SWASH_SPEED], 0.0))
        calm = (
            (np.abs(ref - x[:, State.MOTOR_SPEED]) < t.noise_hold_band)
            & (np.abs(x[:, State.SWASH_SPEED]) <= t.noise_hold_swash_sd * swash_sd)
            & ~self.preview
            & ~self.frozen
        )
        self.calm_count = np.where(calm, self.calm_count + 1, 0)
        enter = calm & (self.calm_count >= t.noise_hold_entry_steps) & (self.plan_kind[:, 0] == _LAW)
        if enter.any():
            e_hold = np.clip(target["e_hold"], -self.v_max, self.v_max)
            self.v_frozen = np.where(enter, e_hold, self.v_frozen)
            self.ref_frozen = np.where(enter, ref, self.ref_frozen)
            self.frozen = self.frozen | enter
            self.w_mean[enter] = 0.0
            self.w_count[enter] = 0.0
        # a held plant's plan memory is holding (its searches in a mixed batch are not applied)
        self.has_plan &= ~self.frozen
        return np.where(self.frozen, self.v_frozen, volts)

    def _lazy(self, x: FloatArray, ref: FloatArray) -> FloatArray | None:
        """The holding voltages without a search, or None (search).

        Only when every plant is settled (plate at rest, within ``fine_band``), its last search chose a stationary
        law (holding, or the law at one gain towards the reference angle, which it then keeps applying),
        its speed has moved less than ``lazy_speed_tol`` since and its set value not at all, and fewer than
        ``lazy_skips`` searches have been skipped since: the search would see the state it held and hold again.
        The plan memory stays (holding, shifted, is holding).
        """
        t = self.tuning
        if t.lazy_skips <= 0 or not self.held.all():
            return None
        w = x[:, State.MOTOR_SPEED]
        ok = (
            (self.skips < t.lazy_skips)
            & (x[:, State.SWASH_SPEED] == 0.0)
            & (np.abs(ref - w) < t.fine_band)
            & (np.abs(w - self.w_search) <= t.lazy_speed_tol)
            & (ref == self.ref_search)
        )
        if not ok.all() or (self.moving is not None and self.moving.any()) or self._hypotheses() is not None:
            return None
        volts = np.empty(self.n)
        _law_voltage(
            x,
            self.ident.rows(),
            np.ascontiguousarray(self.ident.theta[:, 2]),
            self.th_search,
            np.ascontiguousarray(self.plan_gain[:, 0]),
            t.friction_comp_rad,
            t.law_damping_s,
            self.v_max,
            volts,
        )
        self.skips += 1
        self.n_decisions += 1
        return volts

    def _observe(self, sig: Mapping[str, FloatArray]) -> tuple[FloatArray, FloatArray, FloatArray]:
        """Update the identifier and the episode bookkeeping from the new observation; the state, set value and
        the voltage applied last step."""
        x = observed_state(sig)
        ref = sig["reference"]
        v_prev = sig["prev_action"] * self.v_max
        pump_before = self.ident.theta[:, 0].copy()
        est = self.estimator
        # the filter's process noise: wide while a plant moves (the pulses drive the hydraulic mode, far from
        # the linearisation), the filter's own once the plant holds (its plate stuck: the model is exact)
        est.process_scale[:] = np.where(self.frozen, 1.0, self.tuning.estimator_process_scale)
        x_est = est.observe(x, v_prev, self.ident.rows(), self.ident.theta[:, 2])
        engaged = est.engaged
        if not engaged.any():
            self.ident.update(self.prev_x, v_prev, x, self.has_prev)
        else:
            # engaged rows learn from the estimator's transition (the voltage applied over it, the noise
            # declared); a row whose delay was just found forgets what it learnt on mistimed transitions
            if self.variant == "adaptive" and est.changed.any():
                self.ident.reset(est.changed)
            self.ident.update(self.prev_x, v_prev, x, self.has_prev & ~engaged)
            x0, v_applied, y, valid = est.transition()
            self.ident.update(x0, v_applied, y, valid & engaged)
            self.has_plan &= ~est.changed
            x = x_est
        # how far the pump-speed estimate still jumps (decaying memory): an early linearised update can
        # be confident and wrong, so the robust spread is at least the recent jump
        jump = np.where(self.has_prev, np.abs(self.ident.theta[:, 0] - pump_before), 0.0)
        self.pump_jump = np.maximum(jump, self.tuning.robust_jump_decay * self.pump_jump)
        self.prev_x[:] = x
        self.has_prev[:] = True
        # a reference change invalidates the plan
        changed = ~np.isclose(ref, self.last_ref, rtol=0.0, atol=1e-6)
        # a reference whose future is known moves every step: only a jump restarts the step's bookkeeping
        changed &= ~self.preview | ~(np.abs(ref - self.last_ref) <= self.tuning.preview_jump)
        self.has_plan &= ~changed
        self.since_change = np.where(changed, 0.0, self.since_change + self.dt)
        # overshoot is motion beyond the reference in the direction of the last change (as the env scores it)
        self.direction = np.where(changed, np.sign(ref - x[:, State.MOTOR_SPEED]), self.direction)
        self.w_at_change = np.where(changed, x[:, State.MOTOR_SPEED], self.w_at_change)
        # the motor has not yet covered this share of the step: its flow gain is not observed yet
        step = np.abs(ref - self.w_at_change)
        self.still = np.abs(x[:, State.MOTOR_SPEED] - self.w_at_change) < self.tuning.robust_still_share * step
        # the motor has covered that share of a step larger than fine_band in this episode (``once_settled``)
        self.approached |= ~self.still & (step > self.tuning.fine_band)
        self.last_ref = ref.copy()
        # the overshoot peak since the last reference change, as observed
        over_now = np.maximum(-self.direction * (ref - x[:, State.MOTOR_SPEED]), 0.0)
        self.peak_over = np.where(changed, over_now, np.maximum(self.peak_over, over_now))
        # overshoot below this is free of the peak term (it would bias the settled error to one side)
        self.peak_free = np.maximum(self.peak_over, self.tuning.peak_tolerance * np.abs(ref))
        return x, ref, v_prev

    def _future(self, ref: FloatArray) -> dict[str, Any] | None:
        """The future of the known references that move within the horizon (None if none does).

        ``rows`` are those plants; ``r[:, j]`` is the reference ``j`` steps after now (``j = 0 .. h + lead``),
        ``d1``/``d2`` its first and second time derivatives (finite differences; zero beside a jump, where the
        profile is a step). A plant whose reference moves within the horizon has no step to overshoot: its
        overshoot terms are off (:attr:`moving`).
        """
        t = self.tuning
        h = t.horizon
        rows = np.flatnonzero(self.preview)
        count = h + int(round(max(t.flat_lead_s) / self.dt)) + 1
        r = np.stack([self._profile_samples(int(q), int(self.n_decisions[q]), count) for q in rows])
        d1 = np.gradient(r, self.dt, axis=1)
        d2 = np.gradient(d1, self.dt, axis=1)
        jump = np.abs(np.diff(r, axis=1)) > t.preview_jump  # jump[:, i]: between samples i and i + 1
        near = np.zeros(r.shape, dtype=bool)
        c = r.shape[1]
        for sh in (-2, -1, 0, 1):  # d2 at sample j reaches the jumps j - 2 .. j + 1
            lo, hi = max(0, -sh), min(c, c - 1 - sh)
            near[:, lo:hi] |= jump[:, lo + sh : hi + sh]
        d1[near] = 0.0
        d2[near] = 0.0
        move = np.ptp(r[:, : h + 1], axis=1) > 1e-9
        moving = np.zeros(self.n, dtype=bool)
        moving[rows[move]] = True
        self.direction[moving] = 0.0
        self.peak_over[moving] = 0.0
        self.moving = moving
        if not move.any():
            return None  # known but constant over the horizon: planned for as a set value
        return {"rows": rows[move], "r": r[move], "d1": d1[move], "d2": d2[move]}

    def _target(self, x: FloatArray, ref: FloatArray, future: dict[str, Any] | None = None) -> dict[str, FloatArray]:
        """The estimated plant's rows and load, its operating point at the set value, the holding voltage now and
        the direction toward the set value; the reference and the law's target angle over the horizon (moving
        where the reference's future is known: the angle whose flow makes the motor follow it, eqs 29-30)."""
        rows_n = self.ident.rows()
        load = self.ident.theta[:, 2]
        h = self.tuning.horizon
        x_ref, _ = operating_point(rows_n, ref, load)
        th_ref = x_ref[:, State.SWASH_ANGLE]
        p_ref = x_ref[:, State.PRESSURE].copy()
        ref_traj = np.repeat(ref[:, None], h, axis=1)
        th_traj = np.repeat(th_ref[:, None], h, axis=1)
        flat_preview = None
        if future is not None:
            q = future["rows"]
            r, d1, d2 = future["r"], future["d1"], future["d2"]
            th_f, p_f = reference_angles(rows_n[q], load[q], r, d1, d2)
            ref_traj[q] = r[:, 1 : h + 1]
            th_traj[q] = th_f[:, 1 : h + 1]
            th_ref = th_ref.copy()
            th_ref[q] = th_f[:, 1]
            p_ref[q] = p_f[:, h]
            flat_preview = preview_flat_offsets(self.tuning, self.dt, x[q], rows_n[q], load[q], r, d1, d2, th_traj[q])
        toward = np.where(th_ref >= x[:, State.SWASH_ANGLE], 1.0, -1.0)
        toward = np.where(np.abs(ref - x[:, State.MOTOR_SPEED]) > 1.0, np.sign(ref - x[:, State.MOTOR_SPEED]), toward)
        toward[toward == 0.0] = 1.0
        out = {
            "rows": rows_n,
            "load": load,
            "x_ref": x_ref,
            "th_ref": th_ref,
            "p_ref": p_ref,
            "ref_traj": ref_traj,
            "th_traj": th_traj,
            "e_hold": _holding_voltage(x, rows_n),
            "toward": toward,
        }
        if future is not None and flat_preview is not None:
            out["flat_preview"] = flat_preview
            out["preview_rows"] = future["rows"]
        return out

    def _at_rest_near(self, x: FloatArray, ref: FloatArray) -> npt.NDArray[np.bool_]:
        """Plants within ``fine_band`` of the reference with the plate at rest (settled, but for a moving reference)."""
        return (np.abs(ref - x[:, State.MOTOR_SPEED]) < self.tuning.fine_band) & (x[:, State.SWASH_SPEED] == 0.0)

    def _choose(self, x: FloatArray, ref: FloatArray) -> tuple[npt.NDArray[np.bool_], tuple[Any, ...]]:
        """Which plants are settled, and the template arrays (kind, v, gain, flag, off, from) they search.

        Settled plants (within ``fine_band`` of the reference, the plate at rest) search the settled set; a batch
        of settled plants only (most decisions) rolls that smaller set out alone.
        """
        settled = self._at_rest_near(x, ref)
        if self.moving is not None:
            settled &= ~self.moving  # a moving reference is never settled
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
            if "flat_preview" in target:
                # a known moving reference: trajectories that join it instead of steps to a set value
                flat[target["preview_rows"].astype(np.intp, copy=False)] = target["flat_preview"]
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
        if "flat_preview" in target:
            # a known moving reference: the laws that follow it once more, with their Coulomb compensation led by
            # the target's rate, in the place of the families that aim at a fixed angle (overshooting ramps,
            # posicast, coasting); those plants are never settled, so they search the transient set
            q = target["preview_rows"].astype(np.intp, copy=False)[:, None]
            src, dst = self.lead_src, self.lead_dst
            kind[q, dst] = np.where(self.t_kind[src] == _LAW, _LAW_LEAD, self.t_kind[src])[None]
            gain[q, dst] = gain[q, src] * self.tuning.preview_lead_gain_scale
            off[q, dst] = off[q, src]
            v[q, dst] = v[q, src]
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

    def _plan_context(
        self, x: FloatArray, v_prev: FloatArray, target: dict[str, FloatArray], settled: npt.NDArray[np.bool_], k_c: int
    ) -> tuple[npt.NDArray[Any], ...]:
        """The per-plant inputs of the cost kernel (:meth:`_score`) besides the plans, for ``k_c`` plans per plant."""
        t = self.tuning
        ctx: tuple[npt.NDArray[Any], ...] = (
            x,
            target["rows"],
            target["th_traj"],
            target["p_ref"],
            target["ref_traj"],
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
        if self.moving is not None:
            # the final angle of a plan that follows a moving reference is not a steady state to be held
            ctx = ctx[:10] + (np.where(self.moving, t.preview_terminal_weight_steps, ctx[10]),)
        # a settled plant in a mixed batch searches the settled set, padded with copies of its first plan: skipped
        n_live = np.where(settled & (k_c == self.n_cand), self.s_kind.shape[0], k_c - 1).astype(np.int64)
        ctx = (*ctx, n_live)
        return ctx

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
        n, h = x.shape[0], self.tuning.horizon
        k_c = plans[0].shape[0] // n
        ctx = self._plan_context(x, v_prev, target, settled, k_c)
        hyp = self._hypotheses()
        if hyp is None:
            cost, first = self._score(ctx, *plans, per_plant=k_c, prune=True)
            return cost.reshape(n, k_c), first
        # robust scoring while the pump speed is still uncertain: every plan is rolled out on the
        # estimate and on the estimate -+ z sd of the pump speed (the same law and targets: the
        # plan is what the controller believes), and scored by its worst case. Only the plants whose
        # hypotheses differ pay for it: a plant whose three hypotheses are one plant has their worst case
        # equal to its one cost, so it is scored once, pruned, on that plant; the others are pruned on their
        # worst case. Either gives the full search's choice and first voltage, bit for bit (tests/test_mpc.py)
        n_h = hyp.shape[1]
        robust = np.any(hyp != hyp[:, :1], axis=(1, 2))
        by_plant = [a.reshape(n, k_c, h) for a in plans]
        cost = np.empty((n, k_c))
        first = np.empty((n, k_c))
        one = ~robust
        if one.any():
            ctx_1 = tuple(c[one] for c in ctx)
            ctx_1 = (ctx_1[0], hyp[one, 0]) + ctx_1[2:]
            k1, v1, g1, o1 = (a[one].reshape(-1, h) for a in by_plant)
            c1, f1 = self._score(ctx_1, k1, v1, g1, o1, per_plant=k_c, prune=True)
            cost[one], first[one] = c1.reshape(-1, k_c), f1.reshape(-1, k_c)
        if robust.any():
            m = int(robust.sum())
            ctx_h = tuple(np.repeat(c[robust], n_h, axis=0) for c in ctx)
            ctx_h = (ctx_h[0], hyp[robust].reshape(m * n_h, -1)) + ctx_h[2:]

            def rep(a: Any) -> Any:
                return np.repeat(a[robust].reshape(m, 1, k_c, h), n_h, axis=1).reshape(m * n_h * k_c, h)

            kind_h, v_h, gain_h, off_h = (rep(a) for a in by_plant)
            cost_h, first_h = self._score(ctx_h, kind_h, v_h, gain_h, off_h, per_plant=k_c, prune=True, n_hyp=n_h)
            cost[robust] = cost_h.reshape(m, n_h, k_c).max(axis=1)
            first[robust] = first_h.reshape(m, n_h, k_c)[:, 0]
        return cost, first.reshape(n * k_c)

    def _commit(self, plans: Plans, cost: FloatArray, first: FloatArray) -> FloatArray:
        """Keep each plant's best plan as the next warm start, and return its first voltage [V]."""
        n, k_c = cost.shape
        best = np.argmin(cost, axis=1)
        sel = np.arange(n) * k_c + best
        pk, pv, pg, po = (a[sel] for a in plans)
        # keep the structure of the best plan (its feedback law), not its voltages
        self.plan_kind, self.plan_v, self.plan_gain, self.plan_off = pk.copy(), pv.copy(), pg.copy(), po.copy()
        # a stationary law (holding, or the law at one gain towards the reference angle): the next search of an
        # unchanged state would choose it again (see _lazy)
        self.held = (
            (pk == _LAW).all(axis=1) & (pg == pg[:, :1]).all(axis=1) & (po == 0.0).all(axis=1) & (pv == 0.0).all(axis=1)
        )
        self.has_plan[:] = True
        self.n_decisions += 1
        self.last_choice = best
        self.last_cost = cost
        return np.clip(first[sel], -self.v_max, self.v_max)

    def _hypotheses(self) -> FloatArray | None:
        """Kernel rows (n, 3, cols) of the estimate and the estimate -+ a spread of the pump speed, or None.

        The spread is ``robust_z`` sd, at least ``robust_jump_z`` times the estimate's recent jump (not once the plant
        settled after an approach, without declared noise: ``robust_jump_until_settled``), and at least half the box
        until the motor has covered ``robust_still_share`` of its step. None when no plant's spread or sd exceeds
        ``robust_sd`` (rad/s) or robust scoring is off.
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
            jump = self.pump_jump
            if t.robust_jump_until_settled and not self.estimator.filtering:
                # without declared noise, a jump once the plant has settled after an approach is the plant changing (a
                # pump that sagged under a load recovers with it); planned robust to -+ that jump, the MPC slammed the
                # plate across zero (docs/MPC.md, "A plant that changes after it settled"). Under declared noise the
                # jumps are the noise's and the spread damps them (gated there: twice the real_drive limit cycles)
                jump = np.where(self.once_settled, 0.0, jump)
            spread = np.maximum(t.robust_z * sd, t.robust_jump_z * jump)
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
        est = self.ident.theta[:, 0]
        lo, hi = self.ident._LO[0], self.ident._HI[0]
        if t.robust_box_margin is not None:
            # the hypotheses stay within the env's randomisation box (widened by the margin): the prior's
            # sd of a box width would otherwise make the first moves robust to pump speeds far outside it
            b_lo, b_hi = self.cfg.pump_speed_range
            m = t.robust_box_margin * (b_hi - b_lo)
            lo, hi = max(lo, b_lo - m), min(hi, b_hi + m)
        # ... but the estimate itself (the middle hypothesis, and all three of a plant that is not uncertain) is
        # never moved, and the outer ones never cross it: an estimate outside the box is planned on as it is
        # (clipped, a plant identified outside the box was planned on the box's edge, and a certain plant's plans
        # depended on whether another plant of its batch was uncertain)
        lo_row, hi_row = np.minimum(lo, est), np.maximum(hi, est)
        th[:, 1, 0] = np.clip(est - dz, lo_row, hi_row)
        th[:, 2, 0] = np.clip(est + dz, lo_row, hi_row)
        return self.ident.rows(th.reshape(-1, 3)).reshape(self.n, 3, -1)

    def _score(
        self,
        ctx: tuple[npt.NDArray[Any], ...],
        kind: npt.NDArray[np.int8],
        v: FloatArray,
        gain: FloatArray,
        off: FloatArray,
        per_plant: int,
        prune: bool = False,
        n_hyp: int = 1,
    ) -> tuple[FloatArray, FloatArray]:
        """Cost and first voltage of each plan row (``per_plant`` consecutive rows per plant).

        With ``prune`` only the cheapest plan's cost is exact; with ``n_hyp`` > 1 each group of ``n_hyp`` plants is
        one plant's hypotheses, pruned on their worst case (:func:`baselines.mpc_cost.rollout_cost`)."""
        x, rows_n, th_ref, p_ref, ref, load, v_prev, since, direction, peak_free, term_steps, n_live = ctx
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
                t.preview_friction_lead_s_per_rad,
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
            n_live,
            prune,
            n_hyp,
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
