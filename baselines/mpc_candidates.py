"""The sampled MPC's candidate plans: the fixed families of the transient and the settled set, and the flat
speed trajectories filled in per decision. Used by :class:`baselines.mpc.SampledMPC`."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np
import numpy.typing as npt

from baselines.mpc_cost import LAW as _LAW
from baselines.mpc_cost import OPEN as _OPEN
from baselines.mpc_tuning import MPCConfig
from hydro_gym.dynamics import Coef as P  # kernel columns
from hydro_gym.dynamics import State

__all__ = ["CandidateSets", "candidate_sets", "flat_offsets", "preview_flat_offsets", "reference_angles"]

FloatArray = npt.NDArray[np.float64]
#: one set's per-step arrays ``(k, h)``: kind, open voltage, law gain, flag, target offset, share still to go
Templates = tuple[npt.NDArray[Any], ...]


@dataclass(frozen=True, eq=False)
class CandidateSets:
    """The candidate sets of one tuning (see :func:`candidate_sets`).

    Attributes:
        transient: the set searched away from the set value or with the plate moving.
        settled: the smaller set searched within ``fine_band`` of the set value, the plate at rest.
        padded: the settled set padded with holding rows to the transient set's size (for mixed batches).
        flat_idx: the transient rows whose target offsets are flat trajectories (:func:`flat_offsets`).
        families: the transient rows of each family, by name (``hold``, ``law``, ``ramp``, ``overshoot_ramp``,
            ``posicast``, ``flat``, ``burst``, ``coast``, ``pulse``).
    """

    transient: Templates
    settled: Templates
    padded: Templates
    flat_idx: npt.NDArray[np.intp]
    families: dict[str, npt.NDArray[np.intp]]


def candidate_sets(t: MPCConfig) -> CandidateSets:
    """The fixed part of the candidate sets of tuning ``t``, as per-step arrays over the horizon.

    Two sets: the *transient* set (``t_*``), searched while the motor is away from its
    reference or the swashplate moves, and the smaller *settled* set (``s_*``), searched
    within ``fine_band`` of the reference with the plate at rest (most decisions of an
    episode; what it lacks, the transient families, is never chosen there).
    ``flag`` marks what is filled in per decision: +1/-1 a full-stroke step towards/away from
    the reference, 2 a pulse relative to the current holding voltage (its offset in ``v``),
    3 a flat trajectory (:func:`flat_offsets`), 4 a level signed towards the reference.
    The law's target angle is ``theta_ref + off * sgn + frm * (theta_now - theta_ref)``: ``off`` an
    offset signed towards the reference, ``frm`` the share of the way still to go on a ramp.
    """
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

        def arrays(self) -> Templates:
            cols = list(zip(*self.rows, strict=True))
            dtypes = (np.int8, np.float64, np.float64, np.int8, np.float64, np.float64)
            return tuple(np.array(c, dtype=d) for c, d in zip(cols, dtypes, strict=True))

    tr, st = _Set(), _Set()
    fam: dict[str, npt.NDArray[np.intp]] = {}

    def mark(name: str, start: int) -> None:
        fam[name] = np.arange(start, len(tr.rows), dtype=np.intp)

    for c in (tr, st):
        # holding, and the angle law at each gain
        c.add([_LAW] * h, zeros, zeros, [0] * h, zeros, zeros)
        for g in t.law_gains:
            c.add([_LAW] * h, zeros, [g] * h, [0] * h, zeros, zeros)
    fam["hold"], fam["law"] = np.array([0], dtype=np.intp), np.arange(1, 1 + len(t.law_gains), dtype=np.intp)
    i0 = len(tr.rows)
    tr.ramps(t.ramp_steps)
    mark("ramp", i0)
    i0 = len(tr.rows)
    st.ramps(t.settled_ramp_steps)
    # ramps that overshoot the reference angle by d for m more steps, then settle on it
    for d in t.ramp_overshoot:
        for m in t.ramp_overshoot_steps:
            frac = [max(0.0, 1.0 - (k + 1) / m) for k in range(h)]
            bump = [d if m <= k < 2 * m else (d * (k + 1) / m if k < m else 0.0) for k in range(h)]
            tr.add([_LAW] * h, zeros, [g0] * h, [0] * h, bump, frac)
    mark("overshoot_ramp", i0)
    i0 = len(tr.rows)
    # posicast (zero-vibration) steps of the target angle: a share a of the way at once, the rest
    # m steps later; with m half a period of the pressure/inertia mode, the second half of the
    # flow step cancels the ringing the first one started
    for a in t.posicast_shares:
        for m in t.posicast_steps:
            frac = [(1.0 - a) if k < m else 0.0 for k in range(h)]
            tr.add([_LAW] * h, zeros, [g0] * h, [0] * h, zeros, frac)
    mark("posicast", i0)
    i0 = len(tr.rows)
    # flat speed trajectories (filled in per decision by flat_offsets): flag 3
    for _ in range(len(t.flat_rise_s) * len(t.flat_lead_s)):
        tr.add([_LAW] * h, zeros, [g0] * h, [3] * h, zeros, zeros)
    mark("flat", i0)
    i0 = len(tr.rows)
    # full-stroke bursts toward the reference, braking steps, then the law
    for n in t.bang_steps:
        for brake in t.brake_steps:
            m = n + brake
            k = [_OPEN] * m + [_LAW] * (h - m)
            f = [1] * n + [-1] * brake + [0] * (h - m)
            tr.add(k, zeros, [0.0] * m + [g0] * (h - m), f, zeros, zeros)
    mark("burst", i0)
    i0 = len(tr.rows)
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
    mark("coast", i0)
    i0 = len(tr.rows)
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
    mark("pulse", i0)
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
    transient, settled = tr.arrays(), st.arrays()
    flat_idx = np.flatnonzero(transient[3][:, 0] == 3)
    transient[3][transient[3] == 3] = 0
    # the settled set padded to the transient set's size with holding rows, for mixed batches
    pad = len(tr.rows) - len(st.rows)
    padded = tuple(np.concatenate([a, np.repeat(a[:1], pad, axis=0)]) for a in settled)
    return CandidateSets(transient, settled, padded, flat_idx, fam)


def flat_offsets(
    t: MPCConfig, dt: float, x: FloatArray, rows: FloatArray, ref: FloatArray, load: FloatArray, th_ref: FloatArray
) -> FloatArray:
    """Target-angle offsets (n, n_flat, h) that make the motor follow smooth speed trajectories.

    The motor speed is a flat output of eqs (29)-(30) with the swashplate angle as input: for a
    speed trajectory w*(t) (a quintic from the present speed and acceleration to the reference,
    at rest at the end, over a rise time T), eq (30) gives the pressure it needs, P* = (Jm w*' +
    Bm w* + Tmc sgn(w*) + T_L) / Dm, and eq (29) the flow, Q* = Dm w* + Ct P* + (Vt / beta) P*';
    the angle is arctan(Q* / Kp). The plan tracks that angle (led by the swashplate's lag); the
    rollout, not this inversion, decides how good it is.
    """
    h = t.horizon
    w0 = x[:, State.MOTOR_SPEED]
    jm, dm, bm, tmc = rows[:, P.JM], rows[:, P.DM], rows[:, P.BM], rows[:, P.TMC]
    moving = w0 != 0.0
    a0 = np.where(moving, (dm * x[:, State.PRESSURE] - bm * w0 - tmc * np.sign(w0) - load) / jm, 0.0)
    # every (rise time, lead) pair at once: arrays (n, pairs, h)
    rise = np.repeat(np.asarray(t.flat_rise_s, dtype=np.float64), len(t.flat_lead_s))[None, :, None]
    lead = np.tile(np.asarray(t.flat_lead_s, dtype=np.float64), len(t.flat_rise_s))[None, :, None]
    tt = (np.arange(h) + 1.0)[None, None, :] * dt + lead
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


def reference_angles(
    rows: FloatArray, load: FloatArray, w: FloatArray, d1: FloatArray, d2: FloatArray
) -> tuple[FloatArray, FloatArray]:
    """The swashplate angle and the pressure that make the motor follow a speed trajectory (flatness, eqs 29-30).

    ``w``, ``d1``, ``d2``: the speed [rad/s] and its first two time derivatives, ``(n, m)`` (one row per plant of
    ``rows``, under ``load`` ``(n,)``). The pressure is ``P = (Jm w' + Bm w + Tmc sgn(w) + T_L) / Dm`` and the
    flow ``Q = Dm w + Ct P + (Vt / beta) P'``; the angle is ``arctan(Q / Kp)`` (the listing model: ``Q / Kp``),
    clipped to the stop. At a constant speed this is the operating point's angle and pressure.
    """
    col = (slice(None), None)
    jm, dm, bm, tmc = rows[:, P.JM][col], rows[:, P.DM][col], rows[:, P.BM][col], rows[:, P.TMC][col]
    pr = (jm * d1 + bm * w + tmc * np.sign(w) + load[col]) / dm
    dpr = (jm * d2 + bm * d1) / dm
    q = dm * w + rows[:, P.CT][col] * pr + (rows[:, P.VT] / rows[:, P.BETA])[col] * dpr
    ratio = q / rows[:, P.KFLOW][col]
    th = np.where(rows[:, P.LISTING][col] > 0.5, ratio, np.arctan(ratio))
    lim = rows[:, P.THETA_MAX][col]
    return np.clip(th, -lim, lim), pr


def preview_flat_offsets(
    t: MPCConfig,
    dt: float,
    x: FloatArray,
    rows: FloatArray,
    load: FloatArray,
    r: FloatArray,
    d1: FloatArray,
    d2: FloatArray,
    th_traj: FloatArray,
) -> FloatArray:
    """Target-angle offsets (n, n_flat, h) that make the motor join a known moving reference smoothly.

    The flat family of :func:`flat_offsets` for a reference whose future is known: the speed trajectory is the
    reference plus a quintic deviation that starts at the present error and acceleration error and vanishes
    (with its first two derivatives) after the rise time; led by ``flat_lead_s``. ``r``, ``d1``, ``d2``: the
    reference and its derivatives at the next ticks ``j = 0, 1, ...`` (``j = 0`` now); ``th_traj`` ``(n, h)`` the
    law's base target (the reference's own angle at tick ``k + 1``), which the offsets are relative to.
    """
    h = t.horizon
    n = x.shape[0]
    w0 = x[:, State.MOTOR_SPEED]
    jm, dm, bm, tmc = rows[:, P.JM], rows[:, P.DM], rows[:, P.BM], rows[:, P.TMC]
    moving = w0 != 0.0
    a0 = np.where(moving, (dm * x[:, State.PRESSURE] - bm * w0 - tmc * np.sign(w0) - load) / jm, 0.0)
    rise = np.repeat(np.asarray(t.flat_rise_s, dtype=np.float64), len(t.flat_lead_s))[None, :, None]
    lead_steps = np.rint(np.asarray(t.flat_lead_s) / dt).astype(np.intp)
    lead_idx = np.tile(lead_steps, len(t.flat_rise_s))
    j = (np.arange(h) + 1)[None, :] + lead_idx[:, None]  # (pairs, h): the sample each step aims at
    tt = j[None].astype(np.float64) * dt
    s = np.clip(tt / rise, 0.0, 1.0)
    e0 = (w0 - r[:, 0])[:, None, None]
    a0t = (a0 - d1[:, 0])[:, None, None] * rise
    c3 = -10.0 * e0 - 6.0 * a0t
    c4 = 15.0 * e0 + 8.0 * a0t
    c5 = -6.0 * e0 - 3.0 * a0t
    dev = e0 + a0t * s + c3 * s**3 + c4 * s**4 + c5 * s**5
    dev1 = (a0t + 3 * c3 * s**2 + 4 * c4 * s**3 + 5 * c5 * s**4) / rise
    dev2 = (6 * c3 * s + 12 * c4 * s**2 + 20 * c5 * s**3) / rise**2
    done = s >= 1.0
    dev1 = np.where(done, 0.0, dev1)
    dev2 = np.where(done, 0.0, dev2)
    pairs = j.shape[0]
    ws = r[:, j] + dev
    w1 = d1[:, j] + dev1
    w2 = d2[:, j] + dev2
    th, _ = reference_angles(rows, load, ws.reshape(n, -1), w1.reshape(n, -1), w2.reshape(n, -1))
    return th.reshape(n, pairs, h) - th_traj[:, None, :]
