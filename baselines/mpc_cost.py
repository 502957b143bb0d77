"""The sampled MPC's cost kernel: every (plant, candidate plan) row rolled over the horizon and scored, compiled.

:func:`rollout_cost` advances each row with the project's own one-plant step (``hydro_gym.dynamics``), so the
rollouts are the env's physics exactly; only the in-plan angle law and the cost are written here. Used by
:class:`baselines.mpc.SampledMPC`.
"""

from __future__ import annotations

import math

import numba
import numpy as np
import numpy.typing as npt

from hydro_gym.dynamics import Coef as P  # kernel columns

# --- the plant API, imported in this one place (names may move; fix them here only) -------------
from hydro_gym.dynamics import State
from hydro_gym.dynamics import _step_one as _plant_step  # the kernel's one-plant RK4 step (numba)
from hydro_gym.dynamics import _torques as _plant_torques  # the kernel's shaft torques, eqs (27), (30)
from hydro_gym.equilibrium import holding_voltage

__all__ = ["OPEN", "LAW", "LAW_LEAD", "holding_voltage_at", "law_voltage", "rollout_cost"]

FloatArray = npt.NDArray[np.float64]

# Coefficient columns as module constants: numba freezes them into the rollout kernel.
_R, _KT, _KB, _B, _TC_SW, _KFLOW, _DM = P.R, P.KT, P.KB, P.B, P.TC_SW, P.KFLOW, P.DM
_BETA, _VT, _JM = P.BETA, P.VT, P.JM

# Plan step kinds: an open-loop voltage, the in-rollout angle law (see SampledMPC), or the law with its
# Coulomb compensation led by the target's rate (plans that follow a known moving reference).
OPEN, LAW, LAW_LEAD = 0, 1, 2


def holding_voltage_at(x: FloatArray, rows: FloatArray) -> FloatArray:
    """E = R i_hold at the states' angles and pressures (:func:`hydro_gym.equilibrium.holding_voltage`).

    The swashplate sticks for any voltage within R Tc / Kt (about 0.77 V) of this, so it is the
    centre of the stick band: the voltage that holds the plate where it is.
    """
    return holding_voltage(rows, x[:, State.SWASH_ANGLE], x[:, State.PRESSURE])


@numba.njit(cache=True, nogil=True)
def _roll(
    b: int,
    q: int,
    bound: float,
    x0: FloatArray,
    rows: FloatArray,
    kind: npt.NDArray[np.int8],
    volt_open: FloatArray,
    gain: FloatArray,
    off: FloatArray,
    th_ref: FloatArray,
    p_ref: FloatArray,
    ref: FloatArray,
    load: FloatArray,
    t_since: FloatArray,
    direction: FloatArray,
    v_prev: FloatArray,
    peak_prev: FloatArray,
    term_steps: FloatArray,
    w: FloatArray,
    v_max: float,
    dt: float,
    substeps: int,
    first: FloatArray,
    x: FloatArray,
    u: FloatArray,
) -> tuple[float, bool]:
    """Roll plan row ``b`` of plant ``q`` over the horizon; its cost and whether it is complete.

    The rollout stops as soon as its running cost exceeds ``bound`` (every term is non-negative): the cost
    returned is then a lower bound above ``bound``, and the flag false. ``first[b]`` gets the plan's first voltage.
    """
    h = kind.shape[1]
    floor, w_over, w_du, w_sw, fc_rad, td, w_osc = w[0], w[1], w[2], w[3], w[4], w[5], w[6]
    w_over2, w_peak, w_lead = w[7], w[8], w[9]
    hsub = dt / substeps
    p = rows[q]
    for j in range(5):
        x[j] = x0[q, j]
    u[1] = load[q]
    dirn = direction[q]
    band = p[_R] * p[_TC_SW] / p[_KT]
    c = 0.0
    vp = v_prev[q]
    peak = peak_prev[q]
    for k in range(h):
        if kind[b, k] != OPEN:
            # centre of the stick band at this state: the current that cancels the torque at rest
            t_sw0 = _plant_torques(0.0, 0.0, x[2], x[3], 0.0, u[1], p)[0]
            e_hold = p[_R] * (-t_sw0 / p[_KT])
            err = th_ref[q, k] + off[b, k] - x[2]
            g = gain[b, k]
            # the target's rate, fed forward through the back-EMF and viscous drag of the shaft
            rate = (off[b, k + 1] - off[b, k]) / dt + (th_ref[q, k + 1] - th_ref[q, k]) / dt if k + 1 < h else 0.0
            v = e_hold + g * (err + td * (rate - x[1])) + volt_open[b, k]
            if g > 0.0:
                v += (p[_KB] + p[_R] * p[_B] / p[_KT]) * rate
            if g > 0.0:
                # Coulomb compensation: a law that asks for motion leaves the stick band at once
                lead = w_lead * rate if kind[b, k] == LAW_LEAD else 0.0
                v += band * min(max(err / fc_rad + lead, -1.0), 1.0)
        else:
            v = volt_open[b, k]
        v = min(max(v, -v_max), v_max)
        if k == 0:
            first[b] = v
        u[0] = v
        _plant_step(x, u, p, hsub, substeps)
        e = ref[q, k] - x[4]
        over = max(-dirn * e, 0.0)
        if over > peak:
            # the episode's overshoot is its peak: only a new peak costs, once, by its growth
            c += w_peak * (over - peak)
            peak = over
        du = (v - vp) / v_max
        vp = v
        wt = max(t_since[q] + (k + 1) * dt, floor) / floor
        c += wt * (abs(e) + w_over * over + w_over2 * over * over) + w_du * du * du
        if c > bound:
            return c, False  # a lower bound, above the bound: this plan is not chosen
    gain_ss = p[_KFLOW] / p[_DM]
    r = ref[q, h - 1]
    ss_err = gain_ss * abs(math.tan(x[2]) - math.tan(th_ref[q, h - 1]))
    wt = max(t_since[q] + h * dt, floor) / floor
    # the pressure/inertia mode still ringing at the end: its amplitude in rad/s of motor speed
    omega = math.sqrt(p[_BETA] * p[_DM] * p[_DM] / (p[_VT] * p[_JM]))
    dp = (x[3] - p_ref[q]) * p[_DM] / (p[_JM] * omega)
    ring = math.sqrt((x[4] - r) ** 2 + dp * dp)
    return c + wt * (term_steps[q] * ss_err + w_osc * ring) + w_sw * abs(x[1]), True


@numba.njit(cache=True, nogil=True)
def rollout_cost(
    x0: FloatArray,
    rows: FloatArray,
    kind: npt.NDArray[np.int8],
    volt_open: FloatArray,
    gain: FloatArray,
    off: FloatArray,
    th_ref: FloatArray,
    p_ref: FloatArray,
    ref: FloatArray,
    load: FloatArray,
    t_since: FloatArray,
    direction: FloatArray,
    v_prev: FloatArray,
    peak_prev: FloatArray,
    term_steps: FloatArray,
    w: FloatArray,
    v_max: float,
    dt: float,
    substeps: int,
    k_c: int,
    cost: FloatArray,
    first: FloatArray,
    n_live: npt.NDArray[np.int64],
    prune: bool = False,
    n_hyp: int = 1,
) -> None:
    """Roll every (plant, candidate) row over the horizon and score it, in place into ``cost``/``first``.

    The plant is advanced by the project's own one-plant step (``hydro_gym.dynamics``), so the
    rollouts are the env's physics exactly; only the in-plan angle law and the cost are written
    here. Hand-written in numba because it is the hot loop (a NumPy version spends two thirds of
    its time in per-step array overhead). ``w`` holds the weights: time floor, overshoot,
    action change, terminal steps, terminal swash speed, Coulomb-compensation angle, damping time.

    ``ref`` and ``th_ref`` are per plant and horizon step ``(n, h)``: the reference the state after step
    ``k`` is scored against, and the angle the law aims at during step ``k`` (a constant row for a
    constant set value; a moving one when the controller knows the reference's future). The
    terminal terms use the last step's; ``p_ref`` is the pressure that holds the reference at the end.
    A ``LAW_LEAD`` step is the law whose Coulomb compensation also leads by the target's rate (``w[9]`` s/rad
    times it), so that a slowly moving target keeps the plate slipping instead of sticking.

    With ``prune`` each plant's plans are rolled out its last one (the warm start) first, and a rollout stops
    as soon as its running cost exceeds the plant's best complete cost so far (every term of the cost is
    non-negative): the cheapest plan and its cost are exactly those of the full search, the other costs are
    then only lower bounds (each above the best).
    Of each plant's plans only the first ``n_live[q]`` and the warm start (its last) are rolled out; the others
    (the padding of a smaller candidate set, copies of its first plan) get an infinite cost.

    ``n_hyp`` > 1 (robust scoring, with ``prune``): each group of ``n_hyp`` consecutive plants is one plant under
    ``n_hyp`` hypotheses (the same plans and state, its own ``rows``), a plan's score their worst case. Each plan
    is rolled out on every hypothesis in turn, and stops as soon as one hypothesis' running cost exceeds the
    group's best worst case so far (that plan's worst case is above it): the plan of the least worst case, its
    cost on every hypothesis and its first voltage are those of the full search, bit for bit. A stopped plan's
    remaining hypotheses get the stopped cost (above the best), so the worst case over the group still loses.
    """
    x = np.empty(5)
    u = np.empty(2)
    # one group per plant (n_hyp = 1: a plant's plans; n_hyp > 1: its hypotheses' rows, plan by plan)
    for gq in range(kind.shape[0] // (k_c * n_hyp)):
        q0 = gq * n_hyp
        best = np.inf
        for jj in range(k_c):
            # the warm start (the last plan) first: its cost is usually near the best, a tight bound for the rest
            j = k_c - 1 if jj == 0 else jj - 1
            if j >= n_live[q0] and j != k_c - 1:
                for hh in range(n_hyp):
                    cost[(q0 + hh) * k_c + j] = np.inf  # padding: a copy of the plant's first plan, which is rolled out
                    first[(q0 + hh) * k_c + j] = 0.0
                continue
            worst = -np.inf
            stopped = False
            for hh in range(n_hyp):
                b = (q0 + hh) * k_c + j
                if stopped:
                    cost[b] = worst
                    first[b] = 0.0
                    continue
                c, done = _roll(
                    b, q0 + hh, best if prune else np.inf, x0, rows, kind, volt_open, gain, off, th_ref, p_ref,
                    ref, load, t_since, direction, v_prev, peak_prev, term_steps, w, v_max, dt, substeps, first,
                    x, u,
                )  # fmt: skip
                cost[b] = c
                worst = max(worst, c)
                stopped = not done
            if prune and not stopped and worst < best:
                best = worst


@numba.njit(cache=True, nogil=True)
def law_voltage(
    x0: FloatArray,
    rows: FloatArray,
    load: FloatArray,
    th_ref: FloatArray,
    gain: FloatArray,
    fc_rad: float,
    td: float,
    v_max: float,
    out: FloatArray,
) -> None:
    """The first voltage of a stationary law plan (gain ``gain[q]`` towards ``th_ref[q]``, no offsets, open
    voltage 0) at the states ``x0``, as :func:`rollout_cost` computes it, into ``out`` (gain 0: holding)."""
    for q in range(x0.shape[0]):
        p = rows[q]
        t_sw0 = _plant_torques(0.0, 0.0, x0[q, 2], x0[q, 3], 0.0, load[q], p)[0]
        e_hold = p[_R] * (-t_sw0 / p[_KT])
        err = th_ref[q] - x0[q, 2]
        g = gain[q]
        v = e_hold + g * (err + td * (0.0 - x0[q, 1]))
        if g > 0.0:
            band = p[_R] * p[_TC_SW] / p[_KT]
            v += band * min(max(err / fc_rad, -1.0), 1.0)
        out[q] = min(max(v, -v_max), v_max)
