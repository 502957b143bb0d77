"""The verdict: the report's targets as data, checked against its numbers, and a short table.

A :class:`Target` is ``(who, scenario, metric, op, bound)``. ``who`` is a controller name or
``best:FAMILY`` (the family's row with the lowest mean ITAE on that scenario); ``bound`` is a number or a
:class:`Relative` (a factor times another row's metric on the same scenario). :func:`check` resolves each
target on the results and :func:`verdict_table` renders the checks as one markdown table, so a target is
added by one line in :data:`TARGETS`, never by new code. :func:`effort_lines` names who chatters and who
limit-cycles; :func:`ceiling_lines` how far each family's best is from the ceiling.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace
from typing import Any

import numpy as np

__all__ = [
    "CHATTER_RMS_ACTION_CHANGE",
    "HEADLINE_SCENARIO",
    "Relative",
    "Target",
    "TARGETS",
    "fmt",
    "check",
    "verdict_table",
    "effort_lines",
    "ceiling_lines",
]

#: A controller chatters if its mean ``rms_action_change`` on a scenario exceeds this (action
#: units per step, 1 = 24 V: 0.05 is a 1.2 V step-to-step dither after settling).
CHATTER_RMS_ACTION_CHANGE = 0.05
#: The scenario on which each family's best is chosen (lowest mean ITAE).
HEADLINE_SCENARIO = "heldout"
#: Scenarios whose ceiling distances the verdict states.
CEILING_SCENARIOS = ("heldout", "load", "noisy", "delayed", "drift", "sine", "real_drive", "out_of_box")


def fmt(v: float | None, digits: int = 3) -> str:
    """A number for the report: 3 significant digits, scientific outside [0.01, 1e4), "-" for NaN/None."""
    if v is None or (isinstance(v, float) and math.isnan(v)):
        return "-"
    a = abs(v)
    if a != 0 and (a < 1e-2 or a >= 1e4):
        return f"{v:.2e}"
    return f"{v:.{digits}g}"


@dataclass(frozen=True)
class Relative:
    """A bound that is ``factor`` times ``who``'s value of the same metric on ``scenario`` (None: the same)."""

    who: str
    factor: float = 1.0
    scenario: str | None = None


@dataclass(frozen=True)
class Target:
    """One target of the report.

    Attributes:
        who: a controller name, ``best:FAMILY`` (lowest mean ITAE of the family on ``scenario``), or ``all``
            (every row on ``scenario``, one check each).
        scenario: the scenario it is checked on.
        metric: a key of the row's ``metrics``, or ``worst:KEY`` for the row's worst plant.
        op: ``"<="``, ``"<"`` or ``">="``.
        bound: a number, or :class:`Relative`.
        note: why the target exists, in a few words (the table's last column).
    """

    who: str
    scenario: str
    metric: str
    op: str
    bound: float | Relative
    note: str = ""

    def __post_init__(self) -> None:
        """Check the comparison."""
        if self.op not in ("<=", "<", ">="):
            raise ValueError(f"target {self.who}/{self.metric}: op must be <=, < or >=, got {self.op!r}")


_H = HEADLINE_SCENARIO
#: The report's targets. MPC: the sampled MPC's design targets; learned rows: within reach of the
#: adaptive MPC and better than the box-tuned PID; SAC: within 2x of PPO without chatter.
TARGETS: tuple[Target, ...] = (
    Target("mpc_adaptive", _H, "itae", "<=", 0.025, "adaptive MPC"),
    Target("mpc_adaptive", _H, "overshoot_pct", "<=", 1.0, "adaptive MPC"),
    Target("mpc_adaptive", _H, "worst:overshoot_pct", "<=", 5.0, "adaptive MPC, worst plant"),
    Target("mpc_adaptive", _H, "settled", ">=", 1.0, "adaptive MPC settles every plant"),
    Target("mpc_oracle", _H, "itae", "<=", 0.02, "the ceiling"),
    Target("best:rl", _H, "itae", "<", Relative("tuned_pid_robust"), "a pure policy beats the box-tuned PID"),
    Target("best:rl", "nominal", "itae", "<=", Relative("tuned_pid_robust"), "... also on the nominal step"),
    Target("best:rl", _H, "itae", "<=", Relative("mpc_adaptive", 3.0), "a pure policy near the adaptive MPC"),
    Target("best:rl", _H, "overshoot_pct", "<=", 1.0, "pure policy"),
    Target("best:rl", _H, "rms_action_change", "<=", 0.02, "pure policy, no chatter"),
    Target("best:rl", "load", "recovered", ">=", 1.0, "pure policy recovers every load pulse"),
    Target("sac", _H, "itae", "<=", Relative("ppo", 2.0), "SAC within 2x of PPO"),
    Target("sac", _H, "rms_action_change", "<=", 0.03, "SAC without chatter"),
    Target("sac", "load", "recovered", ">=", 1.0, "SAC recovers every load pulse"),
    Target("best:hybrid", _H, "itae", "<=", Relative("mpc_adaptive", 3.0), "a policy inside a planner"),
    Target("best:rl", "noisy", "rms_error_settled", "<=", Relative("mpc_adaptive"), "pure policy filters noise"),
    Target("best:rl", "noisy", "rms_action_change", "<=", 0.03, "pure policy, no chatter on noise"),
    Target("best:rl", "out_of_box", "itae", "<=", Relative("mpc_adaptive", 5.0), "pure policy outside the box"),
    # the real drive: noisy and quantised sensors, delays the controller is not told of, a moving reference
    Target("mpc_adaptive", "noisy", "rms_error_settled", "<=", 0.5, "adaptive MPC filters the 1.2 rad/s noise"),
    Target("mpc_adaptive", "noisy", "rms_action_change", "<=", 0.02, "adaptive MPC without chatter on noise"),
    Target("mpc_adaptive", "noisy", "itae", "<=", Relative("mpc_adaptive", 3.0, _H), "adaptive MPC, noisy"),
    Target("mpc_adaptive", "sine", "rms_error_settled", "<=", 0.3, "adaptive MPC tracks a sine it previews"),
    Target("tuned_pid_robust", "noisy", "rms_action_change", "<=", 0.02, "box-tuned PID without chatter"),
    Target("tuned_pid_robust", "noisy", "limit_cycle", "<=", 0.0, "box-tuned PID, no limit cycle on noise"),
    Target("lqi_adaptive", "noisy", "rms_action_change", "<=", 0.02, "adaptive LQI without chatter"),
    Target("lqi_adaptive", "noisy", "limit_cycle", "<=", 0.0, "adaptive LQI, no limit cycle on noise"),
    Target("all", "delayed", "limit_cycle", "<=", 0.0, "no limit cycle under an untold 2-step delay"),
)


def _resolve(who: str, scenario: str, by: dict[tuple[str, str], dict[str, Any]]) -> str | None:
    """The controller a target's ``who`` names, if it has a row on ``scenario`` (None: no such row).

    ``best:FAMILY`` is the family's row of lowest mean ITAE on :data:`HEADLINE_SCENARIO`, whatever ``scenario``
    is checked, so one controller answers all of a family's targets."""
    if who.startswith("best:"):
        fam = who.split(":", 1)[1]
        rows = [
            r
            for (c, s), r in by.items()
            if s == HEADLINE_SCENARIO and r.get("family") == fam and np.isfinite(r["metrics"].get("itae", math.nan))
        ]
        if not rows:
            return None
        who = min(rows, key=lambda r: r["metrics"]["itae"])["controller"]
    return who if (who, scenario) in by else None


def _value(row: dict[str, Any], metric: str) -> float:
    if metric.startswith("worst:"):
        return float((row.get("worst") or {}).get(metric.split(":", 1)[1], math.nan))
    return float(row["metrics"].get(metric, math.nan))


def check(results: list[dict[str, Any]], targets: tuple[Target, ...] = TARGETS) -> list[dict[str, Any]]:
    """Each target whose rows are in ``results``: ``{who, controller, scenario, metric, op, value, bound,
    bound_text, met, note}`` (a target whose row or reference row is missing is left out)."""
    by = {(r["controller"], r["scenario"]): r for r in results}
    out = []
    for t in targets:
        if t.who == "all":
            out += check(results, tuple(replace(t, who=c) for (c, s) in by if s == t.scenario))
            continue
        name = _resolve(t.who, t.scenario, by)
        if name is None:
            continue
        value = _value(by[(name, t.scenario)], t.metric)
        if isinstance(t.bound, Relative):
            ref_sc = t.bound.scenario or t.scenario
            ref = _resolve(t.bound.who, ref_sc, by)
            if ref is None:
                continue
            bound = t.bound.factor * _value(by[(ref, ref_sc)], t.metric)
            on = "" if ref_sc == t.scenario else f" on {ref_sc}"
            bound_text = f"{'' if t.bound.factor == 1 else f'{t.bound.factor:g} x '}`{ref}`{on} = {fmt(bound)}"
        else:
            bound, bound_text = float(t.bound), fmt(float(t.bound))
        ok = {"<=": value <= bound, "<": value < bound, ">=": value >= bound}[t.op]
        out.append(
            {
                "who": t.who,
                "controller": name,
                "scenario": t.scenario,
                "metric": t.metric,
                "op": t.op,
                "value": value,
                "bound": bound,
                "bound_text": bound_text,
                "met": bool(ok and np.isfinite(value)),
                "note": t.note,
            }
        )
    return out


def verdict_table(checks: list[dict[str, Any]]) -> list[str]:
    """The checks as one markdown table, in :data:`TARGETS`' order."""
    if not checks:
        return ["No target's rows are in this report."]
    lines = ["| target | controller | scenario | metric | value | bound | met |", "|---|---|---|---|---|---|---|"]
    for c in checks:
        who = c["who"] if c["who"] == c["controller"] else f"{c['who']} (`{c['controller']}`)"
        lines.append(
            f"| {c['note'] or who} | {who} | {c['scenario']} | {c['metric']} | {fmt(c['value'])} | "
            f"{c['op']} {c['bound_text']} | {'met' if c['met'] else '**NOT met**'} |"
        )
    return lines


def effort_lines(results: list[dict[str, Any]]) -> list[str]:
    """Who chatters (mean ``rms_action_change`` above :data:`CHATTER_RMS_ACTION_CHANGE` on a scenario) and who
    limit-cycles (an episode with the limit-cycle flag, ``load``, ``noisy``, ``delayed`` or ``drift``, whose
    true speed's peak-to-peak over the last 0.5 s is above 5 % of the reference)."""
    controllers = list(dict.fromkeys(r["controller"] for r in results))
    chatter, cycles = [], []
    for c in controllers:
        rows = [r for r in results if r["controller"] == c]
        ch = [
            f"{r['scenario']} ({fmt(r['metrics']['rms_action_change'])})"
            for r in rows
            if r["metrics"].get("rms_action_change", 0.0) > CHATTER_RMS_ACTION_CHANGE
        ]
        lc = [
            f"{r['scenario']} ({100.0 * r['metrics']['limit_cycle']:.0f} % of {r['n']} episodes)"
            for r in rows
            if r["metrics"].get("limit_cycle", 0.0) > 0.0
        ]
        if ch:
            chatter.append(f"`{c}` on {', '.join(ch)}")
        if lc:
            cycles.append(f"`{c}` on {', '.join(lc)}")
    return [
        f"- **Chattering** (mean RMS action change per step after settling > {CHATTER_RMS_ACTION_CHANGE:g}, "
        f"i.e. {24 * CHATTER_RMS_ACTION_CHANGE:g} V at 24 V): " + ("; ".join(chatter) if chatter else "none") + ".",
        "- **Limit cycles** (on a load, noisy, delayed, drift or real_drive episode, the true speed's peak-to-peak "
        "over the last 0.5 s > 5 % of the reference): " + ("; ".join(cycles) if cycles else "none") + ".",
    ]


def ceiling_lines(results: list[dict[str, Any]]) -> list[str]:
    """For the best of each family on :data:`HEADLINE_SCENARIO` (lowest mean ITAE), its ``ceiling_ratio`` and
    ``ratio_to_mpc_adaptive`` on :data:`CEILING_SCENARIOS`."""
    if not any(r.get("ceiling_ratio") is not None for r in results):
        return ["- **Ceiling**: not measured (no privileged controller such as `mpc_oracle` in this report)."]
    by = {(r["controller"], r["scenario"]): r for r in results}
    lines = []
    for fam in dict.fromkeys(r.get("family", "") for r in results):
        best = _resolve(f"best:{fam}", HEADLINE_SCENARIO, by)
        if best is None:
            continue
        parts = []
        for sc in CEILING_SCENARIOS:
            r = by.get((best, sc))
            if r is not None:
                parts.append(
                    f"{sc}: ITAE {fmt(r['metrics']['itae'])}, {fmt(r.get('ceiling_ratio'))} x the ceiling, "
                    f"{fmt(r.get('ratio_to_mpc_adaptive'))} x mpc_adaptive"
                )
        lines.append(f"- **Best {fam}** (`{best}`, lowest ITAE on {HEADLINE_SCENARIO}): " + "; ".join(parts) + ".")
    return lines
