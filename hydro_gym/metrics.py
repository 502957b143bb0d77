"""Step-response, disturbance and effort metrics of a speed-control run, in SI units.

Every metric is defined once, here, in its docstring, so that the PID baselines, the RL agents
and anyone scoring their own controller use the same numbers. Rise time, overshoot and settling
time come from :func:`control.step_info` (python-control) applied to the response measured from
the step; the integral criteria are trapezoidal integrals over the sampled response.

Conventions:

* ``t`` is the sample time [s], ``y`` the controlled output (motor speed [rad/s]) and
  ``reference`` the set value, either a scalar or an array of the same length as ``t``.
* The step happens at ``t_step`` from the value ``y0`` (default: ``y`` at ``t_step``) to
  ``reference``; times are measured from ``t_step``.
* The error is ``e = reference - y``.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from typing import Any

import control
import numpy as np
import numpy.typing as npt

__all__ = [
    "overshoot_pct",
    "iae",
    "ise",
    "itae",
    "steady_state_error",
    "step_response_metrics",
    "load_disturbance_metrics",
    "effort_metrics",
    "rms_action_change",
    "voltage_total_variation",
    "limit_cycle",
    "rms_error_settled",
    "episode_metrics",
]

FloatArray = npt.NDArray[np.float64]


def _trapezoid(f: FloatArray, t: FloatArray) -> float:
    if f.size < 2:
        return 0.0
    return float(np.sum(0.5 * (f[1:] + f[:-1]) * np.diff(t)))


def iae(t: npt.ArrayLike, error: npt.ArrayLike) -> float:
    """Integral of the absolute error, IAE = int |e(t)| dt [units of e times s]."""
    ta, ea = np.asarray(t, dtype=np.float64), np.asarray(error, dtype=np.float64)
    return _trapezoid(np.abs(ea), ta)


def ise(t: npt.ArrayLike, error: npt.ArrayLike) -> float:
    """Integral of the squared error, ISE = int e(t)^2 dt [units of e squared times s]."""
    ta, ea = np.asarray(t, dtype=np.float64), np.asarray(error, dtype=np.float64)
    return _trapezoid(ea * ea, ta)


def itae(t: npt.ArrayLike, error: npt.ArrayLike, t0: float | None = None) -> Any:
    """Integral of time-weighted absolute error, ITAE = int (t - t0) |e(t)| dt [units of e times s^2].

    Args:
        t: sample times [s], shape ``(n,)``.
        error: error samples, ``(n,)``, or ``(n, batch)`` for many responses on one time grid
            (the tuner's candidates): then one ITAE per column.
        t0: the time origin of the weight (the step time); default ``t[0]``.

    Returns:
        A float, or an array ``(batch,)`` for a 2-D ``error``.
    """
    ta, ea = np.asarray(t, dtype=np.float64), np.asarray(error, dtype=np.float64)
    origin = float(ta[0]) if t0 is None else float(t0)
    if ea.ndim == 2:
        f = (ta - origin)[:, None] * np.abs(ea)
        if ta.size < 2:
            return np.zeros(ea.shape[1])
        return np.sum(0.5 * (f[1:] + f[:-1]) * np.diff(ta)[:, None], axis=0)
    return _trapezoid((ta - origin) * np.abs(ea), ta)


def overshoot_pct(y: npt.ArrayLike, y0: npt.ArrayLike, reference: npt.ArrayLike) -> Any:
    """Peak overshoot past the set value, ``100 max(0, max_t sgn(A) (y - r)) / |A|`` with ``A = r - y0`` [%].

    ``y`` is ``(n,)`` with scalar ``y0`` and ``reference``, or ``(n, batch)`` with ``(batch,)`` ones
    (time along axis 0). A zero step ``A`` gives NaN.
    """
    ya = np.asarray(y, dtype=np.float64)
    r = np.asarray(reference, dtype=np.float64)
    amp = r - np.asarray(y0, dtype=np.float64)
    with np.errstate(divide="ignore", invalid="ignore"):
        peak = np.maximum(0.0, np.max(np.sign(amp) * (ya - r), axis=0))
        out = np.where(amp != 0.0, 100.0 * peak / np.abs(amp), np.nan)
    return float(out) if out.ndim == 0 else out


def steady_state_error(t: npt.ArrayLike, error: npt.ArrayLike, fraction: float = 0.1) -> float:
    """Mean (signed) error over the last ``fraction`` of the window's duration."""
    ta, ea = np.asarray(t, dtype=np.float64), np.asarray(error, dtype=np.float64)
    t_from = ta[-1] - fraction * (ta[-1] - ta[0])
    return float(np.mean(ea[ta >= t_from - 1e-12]))


def _window(
    t: npt.ArrayLike, y: npt.ArrayLike, reference: npt.ArrayLike, t_from: float, t_to: float | None
) -> tuple[FloatArray, FloatArray, FloatArray]:
    """Time (from ``t_from``), output and reference inside ``[t_from, t_to]``; at least two samples."""
    ta = np.asarray(t, dtype=np.float64)
    ya = np.asarray(y, dtype=np.float64)
    ra = np.broadcast_to(np.asarray(reference, dtype=np.float64), ta.shape)
    eps = 1e-9 * max(1.0, abs(float(ta[-1])))
    mask = ta >= t_from - eps
    if t_to is not None:
        mask &= ta <= t_to + eps
    if mask.sum() < 2:
        raise ValueError("the window holds fewer than two samples")
    return ta[mask] - t_from, ya[mask], ra[mask]


def step_response_metrics(
    t: npt.ArrayLike,
    y: npt.ArrayLike,
    reference: float | npt.ArrayLike,
    *,
    t_step: float = 0.0,
    t_end: float | None = None,
    y0: float | None = None,
    settling_band: float = 0.02,
) -> dict[str, float]:
    """Metrics of a step of the set value from ``y0`` to ``reference`` at ``t_step``.

    Definitions (all over the window ``t_step <= t <= t_end``, times measured from ``t_step``,
    the step size is ``A = reference - y0``):

    * ``rise_time_s`` [s]: time from the first crossing of ``y0 + 0.1 A`` to the first crossing of
      ``y0 + 0.9 A`` (10-90 %); NaN if 90 % is never reached.
    * ``overshoot_pct`` [%]: ``100 max(0, max(sign(A) (y - reference))) / |A|``, the peak excursion
      past the set value relative to the step size.
    * ``settling_time_s`` [s]: the time after which ``|y - reference|`` stays below
      ``settling_band |A|`` (2 % band) to the end of the window; NaN if the response is outside
      the band at the end of the window (not settled).
    * ``iae`` [rad], ``ise`` [rad^2/s], ``itae`` [rad s]: integrals of ``|e|``, ``e^2`` and
      ``(t - t_step)|e|`` over the window (see :func:`iae`, :func:`ise`, :func:`itae`).
    * ``steady_state_error`` [rad/s]: mean of ``e`` over the last 10 % of the window.
    * ``peak_time_s`` [s]: time of the largest ``sign(A)(y - y0)``.

    Rise time, overshoot and settling time are computed by :func:`control.step_info` on the
    response ``y - y0`` against the final value ``A``.

    Args:
        t: sample times [s], increasing.
        y: output samples (motor speed [rad/s]).
        reference: the set value after the step; a scalar, or an array like ``t`` whose value at
            ``t_step`` is used for the step metrics (the error integrals use the whole array).
        t_step: time of the step [s].
        t_end: end of the window [s]; default the last sample.
        y0: the output before the step; default ``y`` at ``t_step``.
        settling_band: half-width of the settling band as a fraction of ``|A|``.

    Returns:
        A dict of floats keyed as above.
    """
    tw, yw, rw = _window(t, y, reference, t_step, t_end)
    start = float(yw[0]) if y0 is None else float(y0)
    r_final = float(rw[0])
    amplitude = r_final - start
    e = rw - yw
    out = {
        "iae": iae(tw, e),
        "ise": ise(tw, e),
        "itae": itae(tw, e, 0.0),
        "steady_state_error": steady_state_error(tw, e),
    }
    if amplitude == 0.0 or not np.all(np.isfinite(yw)):
        out.update(rise_time_s=math.nan, overshoot_pct=math.nan, settling_time_s=math.nan, peak_time_s=math.nan)
        return out
    rel = yw - start
    sgn = math.copysign(1.0, amplitude)
    out["peak_time_s"] = float(tw[int(np.argmax(sgn * rel))])
    out["overshoot_pct"] = overshoot_pct(yw, start, r_final)
    if not np.any(sgn * (rel - 0.9 * amplitude) >= 0.0):
        # control.step_info indexes the first 90 % crossing and cannot handle its absence.
        out["rise_time_s"] = math.nan
        out["settling_time_s"] = math.nan
        return out
    info = control.step_info(rel, tw, yfinal=amplitude, SettlingTimeThreshold=settling_band, RiseTimeLimits=(0.1, 0.9))
    out["rise_time_s"] = float(info["RiseTime"])
    # step_info reports a "settling" at the very last sample when only that sample is inside the band;
    # a response counts as settled only if the band holds over at least the last two samples.
    outside = np.abs(rel / amplitude - 1.0) >= settling_band
    out["settling_time_s"] = float(info["SettlingTime"]) if not outside[-2:].any() else math.nan
    return out


def load_disturbance_metrics(
    t: npt.ArrayLike,
    y: npt.ArrayLike,
    reference: float | npt.ArrayLike,
    *,
    t_on: float,
    t_end: float | None = None,
    band: float = 0.02,
    band_abs: float = 0.0,
) -> dict[str, float]:
    """Speed dip under a load pulse that starts at ``t_on``, and the recovery time.

    Definitions over the window ``t_on <= t <= t_end``, with the error ``e = reference - y``
    and the tolerance ``tol = max(band |reference(t_on)|, band_abs)``:

    * ``max_dip`` [rad/s]: the largest ``|e|`` in the window (the speed lost, or gained for a
      negative load, at the worst instant).
    * ``dip_time_s`` [s]: time of ``max_dip`` after ``t_on``.
    * ``recovery_time_s`` [s]: time after ``t_on`` from which ``|e| <= tol`` holds to the end of
      the window; 0 if it holds throughout, NaN if it does not hold at the end of the window.

    Args:
        t: sample times [s].
        y: output samples [rad/s].
        reference: set value, scalar or array like ``t``.
        t_on: the load's onset [s].
        t_end: end of the window [s] (e.g. the next load change); default the last sample.
        band: tolerance as a fraction of the reference.
        band_abs: absolute floor of the tolerance [rad/s] (for references near zero).

    Returns:
        A dict of floats keyed as above.
    """
    tw, yw, rw = _window(t, y, reference, t_on, t_end)
    e = np.abs(rw - yw)
    tol = max(band * abs(float(rw[0])), band_abs)
    k = int(np.argmax(e))
    outside = np.nonzero(e > tol)[0]
    if outside.size == 0:
        recovery = 0.0
    elif outside[-1] >= e.size - 2:
        recovery = math.nan
    else:
        recovery = float(tw[outside[-1] + 1])
    return {"max_dip": float(e[k]), "dip_time_s": float(tw[k]), "recovery_time_s": recovery}


def effort_metrics(
    voltage: npt.ArrayLike, current: npt.ArrayLike | None = None, pressure: npt.ArrayLike | None = None
) -> dict[str, float]:
    """Actuation effort and plant loading of a run.

    * ``rms_voltage`` [V]: ``sqrt(mean(E^2))`` over the samples (uniform sampling assumed).
    * ``peak_current`` [A]: ``max |i|``.
    * ``peak_pressure`` [Pa]: ``max |P_p|``.
    """
    v = np.asarray(voltage, dtype=np.float64)
    out = {"rms_voltage": float(np.sqrt(np.mean(v * v)))}
    if current is not None:
        out["peak_current"] = float(np.max(np.abs(np.asarray(current, dtype=np.float64))))
    if pressure is not None:
        out["peak_pressure"] = float(np.max(np.abs(np.asarray(pressure, dtype=np.float64))))
    return out


def rms_action_change(t: npt.ArrayLike, action: npt.ArrayLike, t_from: float | None = None) -> float:
    """RMS of the per-step action change, sqrt(mean((a_k - a_{k-1})^2)), over the actions from ``t_from``.

    ``action[k]`` is held over ``[t[k], t[k+1]]`` (the series layout of
    :func:`hydro_gym.controllers.rollout`, whose last entry repeats the one before and is not an
    action of its own). The changes counted are those between consecutive actions that both
    start at or after ``t_from``; ``t_from=None`` counts the last half of the run (from
    ``(t[0] + t[-1]) / 2``), the window used when the response never settles. In action units
    (1 = the env's ``max_voltage``, 24 V by default); 0 if fewer than two actions fall in the
    window. A dither that reverses every step by ``d`` scores ``2 d``; a settled controller
    scores about 0.

    Args:
        t: sample times [s].
        action: normalised actions, same length as ``t``.
        t_from: start of the window [s], e.g. the 2 % settling instant.
    """
    ta = np.asarray(t, dtype=np.float64)[:-1]
    aa = np.asarray(action, dtype=np.float64)[:-1]
    start = 0.5 * (float(ta[0]) + float(np.asarray(t, dtype=np.float64)[-1])) if t_from is None else float(t_from)
    eps = 1e-9 * max(1.0, abs(start))
    w = aa[ta >= start - eps]
    if w.size < 2:
        return 0.0
    d = np.diff(w)
    return float(np.sqrt(np.mean(d * d)))


def voltage_total_variation(voltage: npt.ArrayLike) -> float:
    """Total variation of the held voltage, sum_k |E_k - E_{k-1}| [V] over the run.

    ``voltage`` in the series layout (last entry repeats the one before, adding nothing).
    """
    v = np.asarray(voltage, dtype=np.float64)
    return float(np.sum(np.abs(np.diff(v)))) if v.size > 1 else 0.0


def limit_cycle(
    t: npt.ArrayLike,
    y: npt.ArrayLike,
    reference: float | npt.ArrayLike,
    *,
    window: float = 0.5,
    threshold: float = 0.05,
) -> dict[str, float]:
    """Whether the output still oscillates at the end of the run.

    * ``final_peak_to_peak`` [rad/s]: ``max(y) - min(y)`` over the last ``window`` seconds.
    * ``limit_cycle``: 1.0 if ``final_peak_to_peak > threshold |reference(t_end)|`` (5 % of the
      reference by default), else 0.0.
    """
    ta = np.asarray(t, dtype=np.float64)
    ya = np.asarray(y, dtype=np.float64)
    ra = np.broadcast_to(np.asarray(reference, dtype=np.float64), ta.shape)
    w = ta >= float(ta[-1]) - window - 1e-9 * max(1.0, abs(float(ta[-1])))
    ptp = float(np.max(ya[w]) - np.min(ya[w]))
    return {"final_peak_to_peak": ptp, "limit_cycle": float(ptp > threshold * abs(float(ra[-1])))}


def rms_error_settled(
    t: npt.ArrayLike,
    y: npt.ArrayLike,
    reference: float | npt.ArrayLike,
    *,
    t_step: float = 0.0,
    t_end: float | None = None,
    band: float = 0.02,
) -> float:
    """RMS of the error ``reference - y`` [rad/s] after the first settling.

    From the first sample of the window ``[t_step, t_end]`` at which ``|e| <= band |reference|`` (the 2 %
    band reached) to the window's end. A response that never reaches the band is scored over the whole
    window (a failure is not hidden as NaN). On a moving reference (a ramp, a sine) it is the tracking
    error once the speed has caught up.
    """
    tw, yw, rw = _window(t, y, reference, t_step, t_end)
    e = rw - yw
    inside = np.flatnonzero(np.abs(e) <= band * np.abs(rw))
    first = int(inside[0]) if inside.size else 0
    w = e[first:]
    return float(np.sqrt(np.mean(w * w)))


def episode_metrics(
    series: Mapping[str, npt.ArrayLike],
    *,
    t_step: float = 0.0,
    t_end: float | None = None,
    y0: float | None = None,
    load_on: float | None = None,
    load_end: float | None = None,
) -> dict[str, float]:
    """All metrics of one run, from a dict of equally long arrays.

    ``series`` needs ``time``, ``motor_speed`` and ``reference``; ``voltage``, ``current``,
    ``pressure`` and ``action`` are used when present. The step metrics are those of
    :func:`step_response_metrics` on the window from ``t_step`` to ``t_end``; when ``load_on`` is
    given the :func:`load_disturbance_metrics` of a load starting then (ending at ``load_end``) are
    added; the effort metrics of :func:`effort_metrics` and :func:`voltage_total_variation` cover
    the whole run; :func:`rms_action_change` covers the actions after the 2 % settling instant
    (``t_step + settling_time_s``), or the last half of the run if the response never settles;
    :func:`rms_error_settled` covers the step window after the speed first reaches the 2 % band.
    """
    t = np.asarray(series["time"], dtype=np.float64)
    y = np.asarray(series["motor_speed"], dtype=np.float64)
    r = np.asarray(series["reference"], dtype=np.float64)
    out = step_response_metrics(t, y, r, t_step=t_step, t_end=t_end, y0=y0)
    out["rms_error_settled"] = rms_error_settled(t, y, r, t_step=t_step, t_end=t_end)
    if load_on is not None:
        out.update(load_disturbance_metrics(t, y, r, t_on=load_on, t_end=load_end))
    if "voltage" in series:
        out.update(effort_metrics(series["voltage"], series.get("current"), series.get("pressure")))
        out["voltage_total_variation"] = voltage_total_variation(series["voltage"])
    if "action" in series:
        settle = out.get("settling_time_s", math.nan)
        t_from = None if math.isnan(settle) else t_step + settle
        out["rms_action_change"] = rms_action_change(t, series["action"], t_from)
    return out
