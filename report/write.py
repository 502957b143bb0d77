"""Write the report: ``benchmark.md`` from the report dict, and the figures (every number from the dict).

The markdown holds the verdict, one table per scenario (quality), an effort and load table per
scenario, the load pulse table, the robustness summary and the provenance; the figures
are the traces (speed, then one voltage panel per controller), the robustness map and the
learning curves. :func:`staged` makes the set of files appear together or not at all.
"""

from __future__ import annotations

import contextlib
import json
import math
import os
import shutil
import tempfile
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import numpy as np

from hydro_gym.benchmark.suites import HELDOUT_SEED, LOAD_SEED
from hydro_gym.envs import TaskConfig
from report.registry import ReportError
from report.verdict import fmt as _fmt

__all__ = [
    "COLORS",
    "TABLE_METRICS",
    "EFFORT_METRICS",
    "title_for",
    "plot_traces",
    "plot_robustness",
    "plot_learning_curves",
    "write_markdown",
    "OUTPUTS",
    "staged",
]

#: The files a report writes (the figures only when they have something to show); :func:`staged`
#: removes an old one the new report did not write, so no stale figure sits beside the new markdown.
OUTPUTS = ("benchmark.json", "benchmark.md", "traces.png", "robustness.png", "learning_curves.png")
#: Free space a report needs in its folder before any work (the full report writes about 2 MB).
MIN_FREE_BYTES = 16 * 2**20

TABLE_METRICS = (
    "itae",
    "iae",
    "overshoot_pct",
    "rise_time_s",
    "settling_time_s",
    "steady_state_error",
    "rms_error_settled",
)
#: The suites of the real drive, whose true-speed RMS error after settling the summary tabulates.
REAL_DRIVE_SUITES = ("noisy", "delayed", "drift", "sine", "real_drive")
#: Effort and load columns (how hard the controller works the drive): action units (1 = 24 V), V, A, ms.
EFFORT_METRICS = (
    "rms_action_change",
    "voltage_total_variation",
    "rms_voltage",
    "peak_current",
    "controller_ms_per_step",
)
COLORS = {
    "paper_pid": "tab:orange",
    "tuned_pid_robust": "tab:olive",
    "tuned_pid_fc": "tab:green",
    "lqi_adaptive": "darkseagreen",
    "ppo": "tab:blue",
    "sac": "tab:red",
    "ppo_residual_trim": "tab:purple",
    "mpc_adaptive": "tab:cyan",
    "mpc_oracle": "k",
    "mpc_nominal": "tab:brown",
}
_FAMILY_WORDS = {"pid": "PID", "mpc": "MPC", "rl": "RL", "hybrid": "hybrid"}


def _plt() -> Any:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def title_for(families: dict[str, list[str]]) -> str:
    """The report's title, naming what is in it: ``HydroSpeed benchmark: PID (...) against RL (...)``."""
    words = {f: f"{_FAMILY_WORDS[f]} ({', '.join(n)})" for f, n in families.items() if n}
    head = "HydroSpeed benchmark"
    base = [w for f, w in words.items() if f not in ("rl", "hybrid")]  # the model-based baselines
    learned = [w for f, w in words.items() if f in ("rl", "hybrid")]
    if base and learned:
        return f"{head}: {', '.join(base)} against {' and '.join(learned)}"
    return f"{head}: {', '.join(base + learned)}" if words else head


def plot_traces(
    traces: dict[str, dict[str, dict[str, np.ndarray]]], families: dict[str, str], path: Path
) -> dict[tuple[int, int], list[str]]:
    """Speed (top row) and one voltage panel per controller, one column per scenario, first seed of each.

    Each controller's voltage has its own panel, so a chattering controller is visible and a
    +-24 V limit cycle does not hide the others.

    Returns:
        ``{(row, column): [controllers drawn in that panel]}`` (row 0: the speeds).
    """
    plt = _plt()
    names = list(traces)
    if not names:  # a partial report of the random suites only (heldout, load draw no trace): say so in the figure
        fig, ax = plt.subplots(figsize=(4.2, 1.2))
        ax.axis("off")
        ax.text(0.5, 0.5, "no traces: this report has no suite that draws them", ha="center", va="center")
        fig.savefig(path, dpi=72)
        plt.close(fig)
        return {}
    ctrls = list(dict.fromkeys(c for sc in names for c in traces[sc]))
    rows = 1 + len(ctrls)
    fig, axes = plt.subplots(
        rows,
        len(names),
        figsize=(4.2 * len(names), 3.0 + 1.1 * len(ctrls)),
        squeeze=False,
        sharex="col",
        gridspec_kw={"height_ratios": [3.0] + [1.0] * len(ctrls)},
    )
    for j, sc in enumerate(names):
        for ctrl, s in traces[sc].items():
            axes[0, j].plot(s["time"], s["motor_speed"], color=COLORS.get(ctrl), label=ctrl, lw=1.2)
        for i, ctrl in enumerate(ctrls, start=1):
            ax = axes[i, j]
            v = traces[sc].get(ctrl)
            if v is not None:
                ax.plot(v["time"], v["voltage"], color=COLORS.get(ctrl), label=ctrl, lw=0.7)
            ax.set_ylim(-26.0, 26.0)
            ax.set_yticks([-24, 0, 24])
            ax.tick_params(labelsize=6)
            if j == 0:
                ax.set_ylabel(f"{ctrl}\n[V]", fontsize=7)
        closed = list(traces[sc])
        ref = traces[sc][closed[0]]
        axes[0, j].plot(ref["time"], ref["reference"], "k--", lw=0.8, label="reference")
        # Zoom on the set value: an unstable controller's limit cycle would otherwise flatten the others.
        span = float(np.max(np.abs(ref["reference"])))
        axes[0, j].set_ylim(float(np.min(ref["reference"])) - 0.6 * span, float(np.max(ref["reference"])) + 0.6 * span)
        axes[0, j].set_title(sc)
        axes[-1, j].set_xlabel("time [s]")
    axes[0, 0].set_ylabel("motor speed [rad/s]")
    axes[0, 0].legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(path, dpi=72)
    # what each panel shows, read back from the figure
    drawn = {
        (r, c): [ln.get_label() for ln in axes[r, c].get_lines() if ln.get_label() in ctrls]
        for r in range(axes.shape[0])
        for c in range(axes.shape[1])
    }
    plt.close(fig)
    return {k: v for k, v in drawn.items() if v}


def best_per_family(grid: dict[str, Any], families: dict[str, str]) -> dict[str, str]:
    """``{family: controller}``: per family, the in-grid controller with the lowest mean ITAE inside the box."""
    best: dict[str, str] = {}
    for name, summary in grid["summary"].items():
        fam = families.get(name, "other")
        score = summary.get("inside", math.inf)
        if not math.isfinite(score):
            continue
        if fam not in best or score < grid["summary"][best[fam]]["inside"]:
            best[fam] = name
    order = ("pid", "mpc", "rl", "hybrid", "other")
    return {f: best[f] for f in order if f in best}


def plot_robustness(grid: dict[str, Any], path: Path, families: dict[str, str] | None = None) -> None:
    """ITAE over pump speed x bulk modulus, one panel per controller family's best, one shared log colour scale.

    The dashed box is the training range; every cell carries its value; the colour bar is labelled
    with the metric and its unit. All controllers' maps are in ``benchmark.json``.
    """
    plt = _plt()
    from matplotlib.colors import LogNorm

    pumps, betas = np.array(grid["pump_speed"]), np.array(grid["bulk_modulus"])
    fams = families or {}
    best = best_per_family(grid, fams) if fams else {n: n for n in grid["itae"]}
    names = list(best.values()) or list(grid["itae"])
    if not names:  # no controller of this report is in the robustness grid
        return
    fig, axes = plt.subplots(
        1, len(names), figsize=(4.6 * len(names) + 1.2, 4.4), squeeze=False, constrained_layout=True
    )
    all_v = np.concatenate([np.asarray(grid["itae"][n], dtype=float).ravel() for n in names])
    all_v = all_v[np.isfinite(all_v) & (all_v > 0)]
    vmin, vmax = (float(all_v.min()), float(all_v.max())) if all_v.size else (1e-3, 1.0)
    norm = LogNorm(vmin=vmin, vmax=max(vmax, vmin * 1.01))
    box = TaskConfig()
    im = None
    for ax, n in zip(axes[0], names, strict=True):
        v = np.asarray(grid["itae"][n], dtype=float)
        im = ax.imshow(v, origin="lower", aspect="auto", norm=norm, cmap="viridis")
        ax.set_xticks(range(len(betas)), [f"{b / 1e9:g}" for b in betas], fontsize=9)
        ax.set_yticks(range(len(pumps)), [f"{p:g}" for p in pumps], fontsize=9)
        for i in range(len(pumps)):
            for j in range(len(betas)):
                val = v[i, j]
                # dark text on the light (high) end of viridis, white on the dark end
                light = np.isfinite(val) and val > 0 and norm(val) > 0.6
                ax.text(j, i, f"{val:.2g}", ha="center", va="center", fontsize=8, color="k" if light else "w")
        inside_p = np.nonzero((pumps >= box.pump_speed_range[0]) & (pumps <= box.pump_speed_range[1]))[0]
        inside_b = np.nonzero((betas >= box.bulk_modulus_range[0]) & (betas <= box.bulk_modulus_range[1]))[0]
        if inside_p.size and inside_b.size:
            ax.add_patch(
                plt.Rectangle(
                    (inside_b[0] - 0.5, inside_p[0] - 0.5),
                    inside_b[-1] - inside_b[0] + 1,
                    inside_p[-1] - inside_p[0] + 1,
                    fill=False,
                    ls="--",
                    ec="w",
                    lw=1.5,
                )
            )
        fam = fams.get(n)
        ax.set_title(f"{n}" + (f"  (best {fam})" if fam else ""), fontsize=10)
        ax.set_xlabel("bulk modulus [GPa]", fontsize=9)
        ax.set_ylabel("pump speed [rad/s]", fontsize=9)
    if im is not None:
        cb = fig.colorbar(im, ax=axes[0].tolist(), shrink=0.9)
        cb.set_label("ITAE of the nominal step [rad s] (log scale)", fontsize=9)
    fig.suptitle("Robustness: nominal step over pump speed x bulk modulus (dashed: the training box)", fontsize=10)
    fig.savefig(path, dpi=100)
    plt.close(fig)


def plot_learning_curves(curves: dict[str, Any], path: Path) -> None:
    """Per agent set: evaluation return (top) and evaluation ITAE (bottom, log, when recorded) against steps.

    One line per seed; the last fifth of each run is shaded, and each ITAE line's legend entry gives what
    that fifth gained (``report.run.last_fifth_improvement``; flattened means < 5 %).
    """
    plt = _plt()
    n = max(len(curves), 1)
    has_itae = any("itae" in r for runs in curves.values() for r in runs)
    rows = 2 if has_itae else 1
    fig, axes = plt.subplots(rows, n, figsize=(5 * n, 3.2 * rows), squeeze=False)
    for j, (name, runs) in enumerate(curves.items()):
        ax = axes[0, j]
        for r, ls in zip(runs, ("-", "--", ":", "-.") * 4, strict=False):
            steps = np.asarray(r["timesteps"], dtype=float) / 1e6
            ax.plot(steps, r["mean_return"], color=COLORS.get(name), ls=ls, lw=1.2, label=r["run"])
        ax.set_title(f"{name}: eval return (its training reward)", fontsize=9)
        ax.set_xlabel("environment steps [millions]")
        ax.set_ylabel("mean episode return")
        ax.legend(fontsize=7)
        if rows == 2:
            ax = axes[1, j]
            if not any("itae" in r for r in runs):
                ax.text(0.5, 0.5, "no ITAE per evaluation recorded\n(trained before hydro_gym 0.3)", ha="center",
                        va="center", fontsize=9, transform=ax.transAxes)  # fmt: skip
                ax.set_axis_off()
                continue
            for r, ls in zip(runs, ("-", "--", ":", "-.") * 4, strict=False):
                if "itae" not in r:
                    continue
                steps = np.asarray(r["timesteps"], dtype=float) / 1e6
                g = r.get("last_fifth_improvement")
                tag = "n/a" if g is None else f"last fifth {100 * g:+.1f} %"
                ax.semilogy(steps, r["itae"], color=COLORS.get(name), ls=ls, lw=1.2, label=f"{r['run']}: {tag}")
                ax.axvspan(0.8 * steps[-1], steps[-1], color="0.9", zorder=0)
            ax.set_title(f"{name}: eval ITAE (evaluation plants); shaded: last fifth", fontsize=9)
            ax.set_xlabel("environment steps [millions]")
            ax.set_ylabel("mean ITAE [rad s]")
            ax.legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(path, dpi=90)
    plt.close(fig)


def _matrix(res: list[dict[str, Any]], suites: list[str], ctrls: list[str], metric: str, ratio: bool) -> list[str]:
    """One markdown table: a row per controller, a column per suite, ``metric``'s mean (and ITAE / ceiling)."""
    by = {(r["controller"], r["scenario"]): r for r in res}
    cols = [s for s in suites if any((c, s) in by for c in ctrls)]
    lines = ["| controller | " + " | ".join(cols) + " |", "|---" * (len(cols) + 1) + "|"]
    for c in ctrls:
        cells = []
        for sc in cols:
            r = by.get((c, sc))
            if r is None:
                cells.append("")
                continue
            cell = _fmt(r["metrics"].get(metric, math.nan))
            if ratio and r.get("ceiling_ratio") is not None:
                cell += f" ({_fmt(r['ceiling_ratio'], 2)}x)"
            cells.append(cell)
        lines.append(f"| {c} | " + " | ".join(cells) + " |")
    return lines


def write_markdown(report: dict[str, Any], out: Path) -> None:
    """``benchmark.md`` from the report dict (every number comes from ``report``)."""
    res = report["results"]
    scen = report["scenarios"]
    ctrls = list(dict.fromkeys(r["controller"] for r in res))
    partial = {k: v for k, v in report.get("agent_seeds", {}).items() if v.get("missing")}
    L = [
        f"# {report['title']}",
        "",
        f"Generated by `{report['command']}` on {report['generated_utc']} in {report['wall_time_s']['total']:.0f} s. "
        "Every number below comes from `benchmark.json` beside this file.",
        "",
    ]
    if report.get("scope"):
        L += [report["scope"], ""]
    if partial:
        L += [
            "**Partial agent sets** (`--allow-partial`): "
            + "; ".join(
                f"`{k}` on seeds {v['seeds']} of the manifest's {v['manifest_seeds']} (missing {v['missing']})"
                for k, v in partial.items()
            )
            + ".",
            "",
        ]
    L += [
        "## Verdict",
        "",
        *report["verdict"],
        "",
        "How the agents were trained: `agents/README.md`; the variants that lost, with their numbers: "
        "`docs/HISTORY.md`.",
        "",
        "## Every row on every suite",
        "",
        "Mean ITAE [rad s] and, in brackets, ITAE over the ceiling's (`mpc_oracle`) on the same episodes and the "
        "same sensors:",
        "",
        *_matrix(res, list(scen), ctrls, "itae", True),
        "",
        "On the real drive's suites, the true speed's RMS error after it first reaches the 2 % band [rad/s], and "
        "the RMS action change per step after settling (1 = 24 V):",
        "",
        *_matrix(res, list(REAL_DRIVE_SUITES), ctrls, "rms_error_settled", False),
        "",
        *_matrix(res, list(REAL_DRIVE_SUITES), ctrls, "rms_action_change", False),
        "",
        "## Scenarios",
        "",
    ]
    for name, s in scen.items():
        L.append(f"- `{name}`: {s['description']} ({s['n_episodes']} episode(s)).")
    L += [
        "",
        "Controllers: "
        + ", ".join(
            f"`{c}` ({report['controllers'][c]['family']})" if c in report.get("controllers", {}) else f"`{c}`"
            for c in ctrls
        )
        + ". "
        "RL rows are the mean over agent seeds (and plants); `±` is the standard deviation over every "
        "episode (seeds x plants); `seed sd` is the standard deviation of the per-seed means. "
        "Units: ITAE [rad s], IAE [rad], overshoot [%], "
        "rise (10-90 %) and 2 % settling times [s], |steady-state error| [rad/s]; settling time averages the "
        "settled episodes only, `settled` is the fraction that settled.",
        "",
    ]
    has_ceiling = any(r.get("ceiling_ratio") is not None for r in res)
    for name in scen:
        rows = [r for r in res if r["scenario"] == name]
        if not rows:
            continue
        L += [
            f"### {name}",
            "",
            "| controller | n | "
            + " | ".join(TABLE_METRICS)
            + " | settled | seed sd (ITAE) |"
            + (" ITAE / ceiling |" if has_ceiling else ""),
            "|---" * (len(TABLE_METRICS) + 4 + int(has_ceiling)) + "|",
        ]
        for r in rows:
            cells = [
                f"{_fmt(r['metrics'].get(k, math.nan))} ± {_fmt(r['std'].get(k, math.nan), 2)}"
                if r["n"] > 1
                else _fmt(r["metrics"].get(k, math.nan))
                for k in TABLE_METRICS
            ]
            ratio = r.get("ceiling_ratio")
            extra = "" if ratio is None else f" | {_fmt(ratio)}"
            L.append(
                f"| {r['controller']} | {r['n']} | "
                + " | ".join(cells)
                + f" | {_fmt(r['metrics'].get('settled', math.nan), 2)} | "
                f"{_fmt(r['std_over_seeds'].get('itae', math.nan), 2)}{extra} |"
            )
        if name == "load_pulses":
            L.append("")
            L.append(
                "First pulse (+5 N m at 2 s): largest speed dip [rad/s] / recovery to the 2 % band [s]: "
                + "; ".join(
                    f"{r['controller']} {_fmt(r['metrics'].get('max_dip', math.nan))} / "
                    f"{_fmt(r['metrics'].get('recovery_time_s', math.nan))}"
                    for r in rows
                )
                + "."
            )
        if name == "load":
            L += [
                "",
                "Pulse: mean / worst speed dip [rad/s], mean / worst recovery to the 2 % band [s] (of the "
                "episodes that recover), fraction recovered, fraction limit-cycling (peak-to-peak over the last "
                "0.5 s > 5 % of the reference):",
                "",
                "| controller | dip mean | dip worst | recovery mean | recovery worst | recovered | limit cycle |",
                "|---|---|---|---|---|---|---|",
            ]
            for r in rows:
                m, w = r["metrics"], r.get("worst", {})
                L.append(
                    f"| {r['controller']} | {_fmt(m.get('max_dip', math.nan))} | {_fmt(w.get('max_dip', math.nan))} | "
                    f"{_fmt(m.get('recovery_time_s', math.nan))} | {_fmt(w.get('recovery_time_s', math.nan))} | "
                    f"{_fmt(m.get('recovered', math.nan), 2)} | {_fmt(m.get('limit_cycle', math.nan), 2)} |"
                )
        L += [
            "",
            "Effort and load (mean over episodes): RMS action change per step after the 2 % settling time "
            "(last half if unsettled; 1 = 24 V), voltage total variation [V], RMS voltage [V], peak current [A], "
            "controller wall time per step and plant [ms]:",
            "",
            "| controller | " + " | ".join(EFFORT_METRICS) + " |",
            "|---" * (len(EFFORT_METRICS) + 1) + "|",
        ]
        for r in rows:
            L.append(
                f"| {r['controller']} | "
                + " | ".join(_fmt(r["metrics"].get(k, math.nan)) for k in EFFORT_METRICS)
                + " |"
            )
        L.append("")
    L += [
        "## Figures",
        "",
        "Step responses (first seed of each agent): speed on top, then each controller's voltage in its own panel:",
        "",
        "![traces](traces.png)",
        "",
        "Robustness: ITAE of the nominal step over pump speed x bulk modulus (dashed box: training ranges; RL "
        "maps are the mean over seeds):",
        "",
        "![robustness](robustness.png)",
        "",
    ]
    if report["learning_curves"]:
        L += [
            "Learning curves (EvalCallback: the deterministic policy on the run's randomised evaluation episodes, "
            "env seeds seed + 10000.., never the report's plants; top: return under the reward the agent was "
            "trained on; bottom: mean ITAE, where recorded). A curve has *flattened* when the last fifth of "
            "training improves the evaluation ITAE by less than 5 %:",
            "",
            "![learning curves](learning_curves.png)",
            "",
        ]
        conv = [
            (name, r["run"], r["last_fifth_improvement"], r["timesteps"][-1])
            for name, runs in report["learning_curves"].items()
            for r in runs
            if r.get("last_fifth_improvement") is not None
        ]
        if conv:
            L += ["| agent | run | steps | ITAE gain over the last fifth | flattened (< 5 %) |"]
            L += ["|---|---|---|---|---|"]
            L += [
                f"| {n} | {run} | {t:,} | {100 * g:+.1f} % | {'yes' if g < 0.05 else 'no'} |" for n, run, g, t in conv
            ]
            L += [""]
    rob = report["robustness"]
    L += ["Robustness summary, ITAE [rad s] inside / outside the training box (mean over grid points):", ""]
    L += ["| controller | inside | outside | worst |", "|---|---|---|---|"]
    for n, s in rob["summary"].items():
        L.append(f"| {n} | {_fmt(s['inside'])} | {_fmt(s['outside'])} | {_fmt(s['worst'])} |")
    L += [
        "",
        "## Provenance",
        "",
        f"- Plant and episodes: `{report['env']['id']}`'s (hydro_gym {report['versions']['hydro_gym']}; every "
        "version shares them, and the reward plays no part in scoring; each agent's training env is under "
        "Agent training below), settings "
        f"`{json.dumps(report['env']['task_defaults'])}`.",
        f"- Held-out plants: seed {HELDOUT_SEED} (numpy `default_rng`), env seeds {HELDOUT_SEED}..; training "
        f"uses seeds < 100 000. load plants: seed {LOAD_SEED}, env seeds {LOAD_SEED}...",
        "- Agents: " + ("; ".join(f"{k}: {', '.join(v)}" for k, v in report["agents"].items()) or "none") + ".",
        "- Agent training (from each first seed's `run.json`; the benchmark itself uses the env defaults): "
        + "; ".join(f"{k}: `{json.dumps(v)}`" for k, v in report.get("agent_training", {}).items())
        + ".",
        f"- Versions: `{json.dumps(report['versions'])}`.",
        f"- Wall times [s]: `{json.dumps(report['wall_time_s'])}`; cached rows (MPC): "
        f"{'`' + str(report['cache']['dir']) + '`' if report['cache']['used'] else 'off (--no-cache)'}.",
        "",
    ]
    (out / "benchmark.md").write_text("\n".join(L))


@contextlib.contextmanager
def staged(out: Path) -> Iterator[Path]:
    """A temporary folder inside ``out`` to write a report into; its files replace ``out``'s at the end.

    As Git updates a file (write a temporary file beside it, then rename): every file is written into
    ``out/.report-XXXX``; when the block ends without an exception each is renamed over its old
    version (a rename within one folder writes no data, so a full disk cannot stop it half way), an
    old file of :data:`OUTPUTS` that the new report did not write is removed, and the folder goes.
    On an exception the folder is removed and ``out`` is as it was. Nothing else in ``out`` (such as
    ``reports/cache``) is touched.

    Raises:
        ReportError: before the block runs, if ``out`` cannot be created or written or has less than
            :data:`MIN_FREE_BYTES` free.
    """
    try:
        out.mkdir(parents=True, exist_ok=True)
        stage = Path(tempfile.mkdtemp(prefix=".report-", dir=out))
    except OSError as exc:
        raise ReportError(f"cannot write the report into {out}: {exc.strerror or exc}") from None
    try:
        free = shutil.disk_usage(stage).free
        if free < MIN_FREE_BYTES:
            raise ReportError(
                f"cannot write the report into {out}: {free / 2**20:.1f} MiB free of the "
                f"{MIN_FREE_BYTES / 2**20:.0f} MiB it needs"
            )
        yield stage
        written = sorted(p.name for p in stage.iterdir())
        for name in written:
            os.replace(stage / name, out / name)
        for name in OUTPUTS:
            if name not in written:
                (out / name).unlink(missing_ok=True)
    finally:
        shutil.rmtree(stage, ignore_errors=True)
