"""The verdict: plain-words statements generated from the report's numbers, thresholds named here.

* :func:`verdict`: each RL controller against a tuned PID (the goal of the RL work).
* :func:`effort_and_ceiling_lines`: who chatters or limit-cycles, and how far each family's
  best is from the ceiling (``mpc_oracle``) and from ``mpc_adaptive``, when those are registered.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

__all__ = [
    "GOAL_SCENARIOS",
    "NOMINAL_ITAE_TOLERANCE",
    "NOMINAL_OVERSHOOT_TOLERANCE_PP",
    "OVERSHOOT_TIE_PP",
    "CHATTER_RMS_ACTION_CHANGE",
    "HEADLINE_SCENARIO",
    "fmt",
    "verdict",
    "effort_and_ceiling_lines",
]

#: Scenarios where an agent must beat the PID on ITAE and overshoot.
GOAL_SCENARIOS = ("heldout_random", "pump_250", "bulk_5e9")
#: On ``nominal`` an agent "loses" above this multiple of the PID's ITAE ...
NOMINAL_ITAE_TOLERANCE = 1.05
#: ... or above the PID's overshoot plus this many percentage points.
NOMINAL_OVERSHOOT_TOLERANCE_PP = 1.0
#: Overshoots closer than this (percentage points) count as equal in the win/loss lists.
OVERSHOOT_TIE_PP = 0.1
#: A controller chatters if its mean ``rms_action_change`` on a scenario exceeds this (action
#: units per step, 1 = 24 V: 0.05 is a 1.2 V step-to-step dither after settling).
CHATTER_RMS_ACTION_CHANGE = 0.05
#: The scenario on which each family's best is chosen (lowest mean ITAE).
HEADLINE_SCENARIO = "heldout_random"
#: Scenarios whose ceiling distances the verdict states.
CEILING_SCENARIOS = ("heldout_random", "load_random")


def fmt(v: float | None, digits: int = 3) -> str:
    """A number for the report: 3 significant digits, scientific outside [0.01, 1e4), "-" for NaN/None."""
    if v is None or (isinstance(v, float) and math.isnan(v)):
        return "-"
    a = abs(v)
    if a != 0 and (a < 1e-2 or a >= 1e4):
        return f"{v:.2e}"
    return f"{v:.{digits}g}"


def verdict(
    results: list[dict[str, Any]], rl_names: list[str], baseline: str = "tuned_pid"
) -> tuple[list[str], dict[str, Any]]:
    """Plain-words comparison of each RL controller with a tuned PID, generated from the numbers.

    The goal for an agent: lower ITAE and lower overshoot than the PID on :data:`GOAL_SCENARIOS`,
    without losing on ``nominal`` (ITAE above :data:`NOMINAL_ITAE_TOLERANCE` times the PID's, or
    overshoot more than :data:`NOMINAL_OVERSHOOT_TOLERANCE_PP` points above it).
    """
    by = {(r["controller"], r["scenario"]): r for r in results}
    lines: list[str] = []
    goal: dict[str, Any] = {}
    scenarios = [s for s in dict.fromkeys(r["scenario"] for r in results)]
    for rl in rl_names:
        wins: list[str] = []
        losses: list[str] = []
        for sc in scenarios:
            a, b = by.get((rl, sc)), by.get((baseline, sc))
            if a is None or b is None:
                continue
            for k, label in (("itae", "ITAE"), ("overshoot_pct", "overshoot")):
                va, vb = a["metrics"].get(k, math.nan), b["metrics"].get(k, math.nan)
                if not (np.isfinite(va) and np.isfinite(vb)):
                    continue
                text = f"{label} on {sc} ({fmt(va)} vs {fmt(vb)})"
                if k == "overshoot_pct" and abs(va - vb) < OVERSHOOT_TIE_PP:
                    continue  # both essentially equal
                (wins if va < vb else losses).append(text)
        ok = True
        reasons = []
        for sc in GOAL_SCENARIOS:
            a, b = by.get((rl, sc)), by.get((baseline, sc))
            if a is None or b is None:
                ok = False
                reasons.append(f"{sc} missing")
                continue
            for k in ("itae", "overshoot_pct"):
                va, vb = a["metrics"][k], b["metrics"][k]
                if not (va < vb or (k == "overshoot_pct" and va <= vb + 1e-9)):
                    ok = False
                    reasons.append(f"{k} on {sc}: {fmt(va)} >= {fmt(vb)}")
        a, b = by.get((rl, "nominal")), by.get((baseline, "nominal"))
        if a is not None and b is not None:
            if a["metrics"]["itae"] > NOMINAL_ITAE_TOLERANCE * b["metrics"]["itae"]:
                ok = False
                reasons.append(
                    f"nominal ITAE {fmt(a['metrics']['itae'])} > {NOMINAL_ITAE_TOLERANCE:g} x "
                    f"{fmt(b['metrics']['itae'])}"
                )
            if a["metrics"]["overshoot_pct"] > b["metrics"]["overshoot_pct"] + NOMINAL_OVERSHOOT_TOLERANCE_PP:
                ok = False
                reasons.append(
                    f"nominal overshoot {fmt(a['metrics']['overshoot_pct'])} % > "
                    f"{fmt(b['metrics']['overshoot_pct'])} % + {NOMINAL_OVERSHOOT_TOLERANCE_PP:g}"
                )
        goal[rl] = {"met": ok, "reasons": reasons}
        lines.append(
            f"- **{rl.upper()} vs {baseline}** (mean over seeds"
            f"{' and plants' if any(s == 'heldout_random' for s in scenarios) else ''}): "
            f"goal {'MET' if ok else 'NOT met'}" + ("" if ok else f" ({'; '.join(reasons)})") + "."
        )
        lines.append(f"  - RL is better on: {', '.join(wins) if wins else 'nothing'}.")
        lines.append(f"  - RL is worse on: {', '.join(losses) if losses else 'nothing'}.")
    return lines, goal


def effort_and_ceiling_lines(results: list[dict[str, Any]]) -> list[str]:
    """Who chatters, who limit-cycles, and each family's best against the ceiling and ``mpc_adaptive``.

    * chatter: mean ``rms_action_change`` above :data:`CHATTER_RMS_ACTION_CHANGE` on a scenario;
    * limit cycle: any episode of a pulse scenario (``load_random``) with the ``limit_cycle`` flag
      (the speed's peak-to-peak over the last 0.5 s, after the pulse, above 5 % of the reference);
    * ceiling: for the best of each family on :data:`HEADLINE_SCENARIO` (lowest mean ITAE), its
      ``ceiling_ratio`` and ``ratio_to_mpc_adaptive`` on :data:`CEILING_SCENARIOS`, when present.
    """
    lines: list[str] = []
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
    lines.append(
        f"- **Chattering** (mean RMS action change per step after settling > {CHATTER_RMS_ACTION_CHANGE:g}, "
        f"i.e. {24 * CHATTER_RMS_ACTION_CHANGE:g} V at 24 V): " + ("; ".join(chatter) if chatter else "none") + "."
    )
    lines.append(
        "- **Limit cycles** after a load pulse (speed peak-to-peak over the last 0.5 s > 5 % of the reference): "
        + ("; ".join(cycles) if cycles else "none")
        + "."
    )
    if not any(r.get("ceiling_ratio") is not None for r in results):
        lines.append("- **Ceiling**: not measured (no privileged controller such as `mpc_oracle` is registered).")
        return lines
    by = {(r["controller"], r["scenario"]): r for r in results}
    families = list(dict.fromkeys(r.get("family", "") for r in results))
    for fam in families:
        rows = [r for r in results if r.get("family") == fam and r["scenario"] == HEADLINE_SCENARIO]
        rows = [r for r in rows if np.isfinite(r["metrics"].get("itae", math.nan))]
        if not rows:
            continue
        best = min(rows, key=lambda r: r["metrics"]["itae"])
        parts = []
        for sc in CEILING_SCENARIOS:
            r = by.get((best["controller"], sc))
            if r is None:
                continue
            parts.append(
                f"{sc}: ITAE {fmt(r['metrics']['itae'])}, {fmt(r.get('ceiling_ratio'))} x the ceiling, "
                f"{fmt(r.get('ratio_to_mpc_adaptive'))} x mpc_adaptive"
            )
        lines.append(
            f"- **Best {fam}** (`{best['controller']}`, lowest ITAE on {HEADLINE_SCENARIO}): " + "; ".join(parts) + "."
        )
    return lines


def mark(ok: bool) -> str:
    """``met`` or ``NOT met``: how the target lines word a check."""
    return "met" if ok else "NOT met"


#: The RL targets (issue 11), checked on :data:`HEADLINE_SCENARIO` for the RL family's best by mean ITAE.
RL_TARGETS = {"itae_vs_best_pid": 0.5, "overshoot_pct": 2.0, "rms_action_change": 0.05, "goal_vs_mpc_adaptive": 3.0}


def _rl_checks(name: str, by: dict[tuple[str, str], dict[str, Any]], limit: float) -> dict[str, Any]:
    """The RL target checks of one RL row: ``{key: (value, target, met)}`` (see :func:`rl_target_lines`)."""
    m = by[(name, HEADLINE_SCENARIO)]["metrics"]
    checks: dict[str, Any] = {}
    checks["itae"] = (m["itae"], limit, m["itae"] <= limit)
    checks["overshoot_pct"] = (m["overshoot_pct"], 2.0, m["overshoot_pct"] <= 2.0)
    du = m.get("rms_action_change", math.nan)
    checks["rms_action_change"] = (du, 0.05, du <= 0.05)
    nom, nom_ref = by.get((name, "nominal")), by.get(("tuned_pid_robust", "nominal"))
    if nom is not None and nom_ref is not None:
        a, b = nom["metrics"]["itae"], nom_ref["metrics"]["itae"]
        checks["nominal_itae"] = (a, b, a <= b)
    load = by.get((name, "load_random"))
    if load is not None and "recovered" in load["metrics"]:
        rec = load["metrics"]["recovered"]
        checks["load_recovered"] = (rec, 1.0, rec >= 1.0)
    return checks


#: How the per-set line names a missed target.
_CHECK_LABELS = {
    "itae": "ITAE",
    "overshoot_pct": "overshoot",
    "rms_action_change": "rms_action_change",
    "nominal_itae": "nominal ITAE",
    "load_recovered": "load recovery",
}


def rl_target_lines(results: list[dict[str, Any]]) -> tuple[list[str], dict[str, Any]]:
    """Whether the RL family's best meets the RL targets; every number from ``results``.

    The best RL row on :data:`HEADLINE_SCENARIO` is the one of lowest mean ITAE (means over its seeds and
    plants). Targets: ITAE at most ``RL_TARGETS["itae_vs_best_pid"]`` x the best PID's on the same
    scenario, mean overshoot <= 2 %, ``rms_action_change`` <= 0.05; nominal ITAE no worse than
    ``tuned_pid_robust``'s; every ``load_random`` episode recovered; the goal, within 3x of ``mpc_adaptive``.
    A second line checks every RL row the same way, most targets met first, and names what each misses.
    """
    by = {(r["controller"], r["scenario"]): r for r in results}
    head = [
        r for r in results if r["scenario"] == HEADLINE_SCENARIO and np.isfinite(r["metrics"].get("itae", math.nan))
    ]
    rl = [r for r in head if r.get("family") == "rl"]
    pid = [r for r in head if r.get("family") == "pid"]
    if not rl or not pid:
        return [], {}
    best = min(rl, key=lambda r: r["metrics"]["itae"])
    best_pid = min(pid, key=lambda r: r["metrics"]["itae"])
    name, m = best["controller"], best["metrics"]
    limit = RL_TARGETS["itae_vs_best_pid"] * best_pid["metrics"]["itae"]
    checks = _rl_checks(name, by, limit)
    du = checks["rms_action_change"][0]
    mpc = by.get(("mpc_adaptive", HEADLINE_SCENARIO))
    goal = None
    if mpc is not None:
        ratio = m["itae"] / mpc["metrics"]["itae"]
        goal = (ratio, RL_TARGETS["goal_vs_mpc_adaptive"], ratio <= RL_TARGETS["goal_vs_mpc_adaptive"])

    parts = [
        f"ITAE {fmt(checks['itae'][0])} against <= {fmt(limit)} (0.5 x `{best_pid['controller']}`'s "
        f"{fmt(best_pid['metrics']['itae'])}): {mark(checks['itae'][2])}",
        f"mean overshoot {fmt(checks['overshoot_pct'][0])} % against <= 2 %: {mark(checks['overshoot_pct'][2])}",
        f"rms_action_change {fmt(du)} against <= 0.05: {mark(checks['rms_action_change'][2])}",
    ]
    if "nominal_itae" in checks:
        a, b, ok = checks["nominal_itae"]
        parts.append(f"nominal ITAE {fmt(a)} against `tuned_pid_robust`'s {fmt(b)}: {mark(ok)}")
    if "load_recovered" in checks:
        rec, _, ok = checks["load_recovered"]
        parts.append(f"load_random recovered {100 * rec:.0f} % of episodes against 100 %: {mark(ok)}")
    if goal is not None:
        parts.append(f"goal, within 3x of `mpc_adaptive`: {fmt(goal[0])}x, {mark(goal[2])}")
    lines = [
        f"- **RL targets** (the RL family's best on {HEADLINE_SCENARIO} by mean ITAE over its seeds, `{name}`): "
        + "; ".join(parts)
        + "."
    ]
    every = []
    for r in rl:
        c = _rl_checks(r["controller"], by, limit)
        missed = [k for k, v in c.items() if not v[2]]
        every.append((len(c) - len(missed), -r["metrics"]["itae"], r["controller"], len(c), missed, c))
    every.sort(reverse=True)
    per = []
    for n_met, _, ctrl, n, missed, c in every:
        why = ", ".join(f"{_CHECK_LABELS[k]} {fmt(c[k][0])}" for k in missed)
        per.append(f"`{ctrl}` {n_met} of {n}" + (f" (not: {why})" if missed else " (all)"))
    lines.append("- **RL targets, every RL row** (the same checks; most met first): " + "; ".join(per) + ".")
    out: dict[str, Any] = {k: {"value": v[0], "target": v[1], "met": bool(v[2])} for k, v in checks.items()}
    out["controller"] = name
    out["all_met"] = all(v[2] for v in checks.values())
    out["per_controller"] = {e[2]: {"met": e[0], "of": e[3], "missed": e[4]} for e in every}
    return lines, out


#: The MPC targets (issue 10) on :data:`HEADLINE_SCENARIO`: the adaptive MPC's ITAE, mean and worst-plant
#: overshoot and settled share, and the oracle's ITAE.
MPC_TARGETS = {
    "adaptive_itae": 0.025,
    "adaptive_overshoot_pct": 1.0,
    "adaptive_worst_overshoot_pct": 5.0,
    "oracle_itae": 0.02,
}


def mpc_target_lines(results: list[dict[str, Any]]) -> tuple[list[str], dict[str, Any]]:
    """Whether ``mpc_adaptive`` and ``mpc_oracle`` meet the MPC targets on :data:`HEADLINE_SCENARIO`; from ``results``.

    Empty when either row is missing. The decision time per plant is the report's batched
    ``controller_ms_per_step``; the one-plant, one-core median is ``perf/bench_mpc.py``'s.
    """
    by = {(r["controller"], r["scenario"]): r for r in results}
    ad, orc = by.get(("mpc_adaptive", HEADLINE_SCENARIO)), by.get(("mpc_oracle", HEADLINE_SCENARIO))
    if ad is None or orc is None:
        return [], {}
    m, w = ad["metrics"], ad.get("worst") or {}
    t = MPC_TARGETS
    checks = {
        "adaptive_itae": (m["itae"], t["adaptive_itae"], m["itae"] <= t["adaptive_itae"]),
        "adaptive_overshoot_pct": (
            m["overshoot_pct"],
            t["adaptive_overshoot_pct"],
            m["overshoot_pct"] <= t["adaptive_overshoot_pct"],
        ),
        "adaptive_worst_overshoot_pct": (
            w.get("overshoot_pct", math.nan),
            t["adaptive_worst_overshoot_pct"],
            w.get("overshoot_pct", math.nan) <= t["adaptive_worst_overshoot_pct"],
        ),
        "adaptive_settled": (m.get("settled", math.nan), 1.0, m.get("settled", math.nan) >= 1.0),
        "oracle_itae": (orc["metrics"]["itae"], t["oracle_itae"], orc["metrics"]["itae"] <= t["oracle_itae"]),
    }

    def part(label: str, key: str, unit: str = "", op: str = "<=") -> str:
        value, target, ok = checks[key]
        return f"{label} {fmt(value)}{unit} against {op} {fmt(target)}{unit}: {mark(ok)}"

    settled = checks["adaptive_settled"]
    parts = [
        part("`mpc_adaptive` ITAE", "adaptive_itae"),
        part("mean overshoot", "adaptive_overshoot_pct", " %"),
        part("worst plant", "adaptive_worst_overshoot_pct", " %"),
        f"settled {100 * settled[0]:.0f} % against 100 %: {mark(settled[2])}",
        part("`mpc_oracle` ITAE", "oracle_itae"),
    ]
    ms = m.get("controller_ms_per_step")
    tail = f" (decision time per plant in the report's batches: {fmt(ms)} ms; one plant, one core: `perf/bench_mpc.py`)"
    lines = [f"- **MPC targets** (issue 10, on {HEADLINE_SCENARIO}): " + "; ".join(parts) + (tail if ms else "") + "."]
    out: dict[str, Any] = {k: {"value": v[0], "target": v[1], "met": bool(v[2])} for k, v in checks.items()}
    out["all_met"] = all(v[2] for v in checks.values())
    return lines, out
