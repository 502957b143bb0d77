"""The benchmark report: open loop, the paper's PID, the tuned PID, PPO and SAC on HydroSpeed-v0.

One command regenerates ``reports/benchmark.md``, ``reports/benchmark.json`` and the PNG figures::

    python -m report                       # the shipped agents in agents/pretrained/
    python -m report --n-plants 5 --grid small --out /tmp/report   # a quick look

Scenarios (all run through the env, 5 ms control period, 24 V and 3 A drive limits):

* ``nominal``: step from rest to ``NOMINAL_REFERENCE`` on the nominal plant, no load, 2 s.
* ``load_pulses``: the paper's Fig 9 load (+5 N m over 2-3 s, -5 N m over 6-7 s) while holding
  ``NOMINAL_REFERENCE`` on the nominal plant, 8 s; ITAE etc. over the whole run, ``max_dip`` and
  ``recovery_time_s`` for the first pulse.
* ``reversal``: ``+NOMINAL_REFERENCE`` then ``-NOMINAL_REFERENCE`` from 1 s, 2 s; step metrics of the
  reversal (window 1-2 s, step size 2 x reference).
* ``pump_250`` / ``bulk_5e9``: the nominal step with the pump at 250 rad/s (paper Fig 17) / the bulk
  modulus at 5 GPa (paper Fig 18).
* ``heldout_random``: ``--n-plants`` plants with pump speed and bulk modulus uniform in the training
  ranges and a reference uniform in 20-80 rad/s of random sign, from rest, drawn from
  ``HELDOUT_SEED`` (training uses seeds < 100 000 for its plants; these env seeds start at
  ``HELDOUT_SEED``).

The open loop is the paper's 10 V step (Fig 7/8): a constant voltage cannot hold an intermediate
speed (the swashplate is statically unstable between its stops), so it is scored against its own
steady-state speed, in ``nominal`` and ``load_pulses`` only.
"""

from __future__ import annotations

import argparse
import dataclasses
import glob
import json
import math
import sys
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
if str(ROOT) not in sys.path:
    sys.path.insert(0, str(ROOT))

from baselines.paper import fig9_load  # noqa: E402  (the paper's Fig 9 load profile)

ENV_ID = "HydroSpeed-v0"
NOMINAL_REFERENCE = 60.0  # rad/s, mid-range of the training references (20-80 rad/s)
OPEN_LOOP_VOLTAGE = 10.0  # V, the paper's open-loop step (Fig 7)
HELDOUT_SEED = 20_091_000  # seeds of the held-out plants; training never uses seeds this large
TRAIN_PUMP_RANGE = (150.0, 250.0)
TRAIN_BULK_RANGE = (1.0e9, 5.0e9)
GRIDS = {
    "full": ((120.0, 150.0, 183.3, 216.7, 250.0, 300.0), (0.6e9, 1.0e9, 1.45e9, 2.5e9, 5.0e9, 8.0e9)),
    "small": ((120.0, 183.3, 300.0), (0.6e9, 1.45e9, 8.0e9)),
}
#: Metric keys of the report, renamed from :func:`hydro_gym.metrics.episode_metrics`.
RENAME = {
    "overshoot": "overshoot_pct",
    "rise_time": "rise_time_s",
    "settling_time": "settling_time_s",
    "peak_time": "peak_time_s",
    "recovery_time": "recovery_time_s",
    "dip_time": "dip_time_s",
}
TABLE_METRICS = ("itae", "iae", "overshoot_pct", "rise_time_s", "settling_time_s", "steady_state_error")


# --------------------------------------------------------------------------- scenarios
@dataclass
class Scenario:
    """One benchmark scenario: env keywords, one reset-options dict per episode, metric windows."""

    name: str
    description: str
    env_kwargs: dict[str, Any]
    episodes: list[dict[str, Any]]
    t_step: float = 0.0
    t_end: float | None = None
    load_on: float | None = None
    load_end: float | None = None
    open_loop: bool = False
    seeds: list[int] = field(default_factory=list)


def reversal_reference(t: float) -> float:
    """+NOMINAL_REFERENCE until 1 s, then -NOMINAL_REFERENCE [rad/s]."""
    return NOMINAL_REFERENCE if t < 1.0 else -NOMINAL_REFERENCE


def _rest() -> list[float]:
    return [0.0] * 5


def _nominal_plant() -> dict[str, float]:
    from hydro_gym.params import PlantParams

    p = PlantParams()
    return {"pump_speed": p.pump_speed_rad_s, "bulk_modulus": p.bulk_modulus_pa}


def open_loop_speed(load_torque: float = 0.0) -> float:
    """Steady-state motor speed [rad/s] of the nominal plant under OPEN_LOOP_VOLTAGE (swashplate on its stop)."""
    from hydro_gym.dynamics import State
    from hydro_gym.envs.config import TaskConfig
    from hydro_gym.equilibrium import on_stop

    return float(on_stop(TaskConfig().base_params, OPEN_LOOP_VOLTAGE, load_torque)[State.MOTOR_SPEED])


def in_training_box(pump_speed: float, bulk_modulus: float) -> bool:
    """Whether a plant lies inside the training randomisation ranges."""
    return (
        TRAIN_PUMP_RANGE[0] <= pump_speed <= TRAIN_PUMP_RANGE[1]
        and TRAIN_BULK_RANGE[0] <= bulk_modulus <= TRAIN_BULK_RANGE[1]
    )


def heldout_plants(n: int, seed: int = HELDOUT_SEED) -> list[dict[str, float]]:
    """``n`` held-out plants and references, uniform in the training ranges, from ``seed``."""
    rng = np.random.default_rng(seed)
    out = []
    for _ in range(n):
        pump = rng.uniform(*TRAIN_PUMP_RANGE)
        beta = rng.uniform(*TRAIN_BULK_RANGE)
        ref = rng.uniform(20.0, 80.0) * (1.0 if rng.uniform() < 0.5 else -1.0)
        out.append({"pump_speed": float(pump), "bulk_modulus": float(beta), "reference": float(ref)})
    return out


def build_scenarios(n_plants: int = 100) -> dict[str, Scenario]:
    """The six scenarios of the report (see the module docstring)."""
    nom = _nominal_plant()
    step = {"reference": NOMINAL_REFERENCE, "load_torque": 0.0, "initial_state": _rest()}
    base = {"domain_randomization": False}
    sc = [
        Scenario(
            "nominal",
            f"step 0 -> {NOMINAL_REFERENCE:g} rad/s, nominal plant, no load, 2 s",
            dict(base),
            [{**step, **nom}],
        ),
        Scenario(
            "load_pulses",
            f"hold {NOMINAL_REFERENCE:g} rad/s from rest under the Fig 9 load (+5 N m 2-3 s, "
            "-5 N m 6-7 s), nominal plant, 8 s",
            {**base, "episode_seconds": 8.0},
            [{**step, **nom, "load_torque": fig9_load}],
            load_on=2.0,
            load_end=3.0,
        ),
        Scenario(
            "reversal",
            f"+{NOMINAL_REFERENCE:g} rad/s, reversed to -{NOMINAL_REFERENCE:g} rad/s at 1 s; "
            "metrics of the reversal (1-2 s)",
            dict(base),
            [{**step, **nom, "reference": reversal_reference}],
            t_step=1.0,
        ),
        Scenario(
            "pump_250",
            "nominal step with the pump at 250 rad/s (paper Fig 17)",
            dict(base),
            [{**step, **nom, "pump_speed": 250.0}],
        ),
        Scenario(
            "bulk_5e9",
            "nominal step with the bulk modulus at 5 GPa (paper Fig 18)",
            dict(base),
            [{**step, **nom, "bulk_modulus": 5.0e9}],
        ),
        Scenario(
            "heldout_random",
            f"{n_plants} plants uniform in pump {TRAIN_PUMP_RANGE} rad/s x bulk "
            f"{TRAIN_BULK_RANGE} Pa, reference +-U(20, 80) rad/s from rest, seed {HELDOUT_SEED}",
            dict(base),
            [{**p, "load_torque": 0.0, "initial_state": _rest()} for p in heldout_plants(n_plants)],
        ),
    ]
    for s in sc:
        s.seeds = [HELDOUT_SEED + i for i in range(len(s.episodes))]
    return {s.name: s for s in sc}


# --------------------------------------------------------------------------- controllers
def open_loop_factory() -> Callable[[], Any]:
    """The paper's open-loop 10 V step (``baselines.paper.OpenLoop``)."""
    from baselines import paper

    return lambda: paper.OpenLoop(OPEN_LOOP_VOLTAGE)


def paper_pid_factory() -> Callable[[], Any]:
    """The paper's cascade PID, Kp=0.1, KI=1, Kd=0 around the angle P loop (``baselines.paper.PaperCascade``)."""
    from baselines import paper

    return lambda: paper.PaperCascade()


def tuned_pid_factory(robust: bool = False) -> Callable[[], Any]:
    """The tuned cascade PID: ``CascadePID`` with the gains of ``baselines/tuned_gains.json``.

    ``robust=True``: the gains tuned over the nominal plant and the four corners of the
    randomisation box (``baselines/tuned_gains_robust.json``, ``python -m baselines.tune --plants
    robust``), the PID an engineer would tune for a plant whose pump speed and oil are uncertain.
    """
    from baselines import pid, tune

    gains = tune.load_tuned_gains(tune.GAINS_PATH.with_name("tuned_gains_robust.json") if robust else tune.GAINS_PATH)
    return lambda: pid.CascadePID(gains)


@dataclass
class ControllerSpec:
    """A controller of the report: a name and one factory per seed (PIDs have one "seed")."""

    name: str
    factories: list[Callable[[], Any]]
    labels: list[str]
    paths: list[str] = field(default_factory=list)


def rl_spec(name: str, paths: list[str]) -> ControllerSpec:
    from agents.policy import load_controller

    def loader(p: str) -> Callable[[], Any]:
        cache: dict[str, Any] = {}

        def make() -> Any:
            if "c" not in cache:
                cache["c"] = load_controller(p, name=name)
            return cache["c"]

        return make

    return ControllerSpec(name, [loader(p) for p in paths], [Path(p).parent.name for p in paths], list(paths))


# --------------------------------------------------------------------------- rollouts
def run_episodes(
    make_controller: Callable[[], Any],
    scenario: Scenario,
    reference_override: float | Callable[[float], float] | None = None,
) -> list[dict[str, np.ndarray]]:
    """Run every episode of ``scenario`` in lockstep (one env each) through one controller instance.

    The batched counterpart of :func:`hydro_gym.controllers.rollout`, with the same series layout
    (states at ``time[k]``, inputs held over ``[time[k], time[k+1]]``): the controller sees the
    batch of observations at once (the PIDs and the SB3 policies are both batched), so one policy
    call serves every plant of a step; ``tests/test_benchmark.py`` checks it against ``rollout``.
    """
    from hydro_gym.controllers import SERIES_INPUT_KEYS, SERIES_STATE_KEYS
    from hydro_gym.envs import make

    episodes = scenario.episodes
    envs = [make(ENV_ID, **scenario.env_kwargs) for _ in episodes]
    obs_list, infos = [], []
    for env, opts, seed in zip(envs, episodes, scenario.seeds, strict=True):
        o = dict(opts)
        if reference_override is not None:
            o["reference"] = reference_override
        obs, info = env.reset(seed=seed, options=o)
        obs_list.append(obs)
        infos.append([info])
    obs = np.stack(obs_list)
    ctrl = make_controller()
    if callable(getattr(ctrl, "reset", None)):
        ctrl.reset()
    done = np.zeros(len(envs), dtype=bool)
    start = np.ones(len(envs), dtype=bool)
    state = None
    while not done.all():
        action, state = ctrl.predict(obs, state=state, episode_start=start, deterministic=True)
        start = np.zeros(len(envs), dtype=bool)
        action = np.asarray(action, dtype=np.float32).reshape(len(envs), -1)
        for i, env in enumerate(envs):
            if done[i]:
                continue
            o, _, term, trunc, info = env.step(action[i])
            obs[i] = o
            infos[i].append(info)
            done[i] = bool(term or trunc)
    for env in envs:
        env.close()
    out = []
    for inf in infos:
        s = {"time": np.array([float(i["time"]) for i in inf])}
        for key in SERIES_STATE_KEYS:
            s[key] = np.array([float(i[key]) for i in inf])
        for key in SERIES_INPUT_KEYS:
            held = [float(i[key]) for i in inf[1:]]
            s[key] = np.array(held + held[-1:])
        out.append(s)
    return out


def score(s: dict[str, np.ndarray], scenario: Scenario) -> dict[str, float]:
    """Metrics of one episode (``hydro_gym.metrics.episode_metrics``, renamed; |steady-state error|)."""
    from hydro_gym import metrics

    m = metrics.episode_metrics(
        s, t_step=scenario.t_step, t_end=scenario.t_end, load_on=scenario.load_on, load_end=scenario.load_end
    )
    out = {RENAME.get(k, k): float(v) for k, v in m.items()}
    out["steady_state_error"] = abs(out["steady_state_error"])
    out["settled"] = 0.0 if math.isnan(out.get("settling_time_s", math.nan)) else 1.0
    return out


def aggregate(per_seed: list[list[dict[str, float]]]) -> dict[str, Any]:
    """Mean, std over every episode (seeds x plants), std of the per-seed means, and counts."""
    rows = [m for seed_rows in per_seed for m in seed_rows]
    keys = sorted({k for m in rows for k in m})
    mean, std, seed_std = {}, {}, {}
    for k in keys:
        v = np.array([m.get(k, math.nan) for m in rows], dtype=float)
        finite = v[np.isfinite(v)]
        mean[k] = float(finite.mean()) if finite.size else math.nan
        std[k] = float(finite.std()) if finite.size else math.nan
        seed_means = [
            np.nanmean([m.get(k, math.nan) for m in sr])
            if any(np.isfinite(m.get(k, math.nan)) for m in sr)
            else math.nan
            for sr in per_seed
        ]
        sm = np.array(seed_means, dtype=float)
        sm = sm[np.isfinite(sm)]
        seed_std[k] = float(sm.std()) if sm.size > 1 else 0.0
    return {"metrics": mean, "std": std, "std_over_seeds": seed_std, "n": len(rows), "n_seeds": len(per_seed)}


# --------------------------------------------------------------------------- figures
def _plt() -> Any:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


COLORS = {
    "open_loop": "0.6",
    "paper_pid": "tab:orange",
    "tuned_pid": "tab:green",
    "tuned_pid_robust": "tab:olive",
    "ppo": "tab:blue",
    "ppo_residual": "tab:purple",
    "sac": "tab:red",
}
CONTROLLERS = tuple(COLORS)
RL_NAMES = ("ppo", "sac", "ppo_residual")


def plot_traces(traces: dict[str, dict[str, dict[str, np.ndarray]]], path: Path) -> None:
    """Motor speed and voltage against time, one column per scenario, first seed of each controller."""
    plt = _plt()
    names = list(traces)
    fig, axes = plt.subplots(2, len(names), figsize=(4.2 * len(names), 6), squeeze=False, sharex="col")
    for j, sc in enumerate(names):
        for ctrl, s in traces[sc].items():
            axes[0, j].plot(s["time"], s["motor_speed"], color=COLORS.get(ctrl), label=ctrl, lw=1.2)
            axes[1, j].plot(s["time"], s["voltage"], color=COLORS.get(ctrl), lw=0.8)
        closed = [c for c in traces[sc] if c != "open_loop"] or list(traces[sc])
        ref = traces[sc][closed[0]]
        axes[0, j].plot(ref["time"], ref["reference"], "k--", lw=0.8, label="reference")
        # Zoom on the set value: an unstable controller's limit cycle would otherwise flatten the others.
        span = float(np.max(np.abs(ref["reference"])))
        axes[0, j].set_ylim(float(np.min(ref["reference"])) - 0.6 * span, float(np.max(ref["reference"])) + 0.6 * span)
        axes[0, j].set_title(sc)
        axes[1, j].set_xlabel("time [s]")
    axes[0, 0].set_ylabel("motor speed [rad/s]")
    axes[1, 0].set_ylabel("voltage [V]")
    axes[0, 0].legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(path, dpi=72)
    plt.close(fig)


def plot_robustness(grid: dict[str, Any], path: Path) -> None:
    """ITAE over pump speed x bulk modulus per controller; the dashed box is the training range."""
    plt = _plt()
    pumps, betas = np.array(grid["pump_speed"]), np.array(grid["bulk_modulus"])
    names = list(grid["itae"])
    fig, axes = plt.subplots(1, len(names), figsize=(4.0 * len(names), 3.4), squeeze=False)
    all_v = np.concatenate([np.asarray(grid["itae"][n], dtype=float).ravel() for n in names])
    all_v = all_v[np.isfinite(all_v) & (all_v > 0)]
    vmin, vmax = (float(all_v.min()), float(all_v.max())) if all_v.size else (1e-3, 1.0)
    from matplotlib.colors import LogNorm

    for ax, n in zip(axes[0], names, strict=True):
        v = np.asarray(grid["itae"][n], dtype=float)
        im = ax.imshow(v, origin="lower", aspect="auto", norm=LogNorm(vmin=vmin, vmax=vmax), cmap="viridis")
        ax.set_xticks(range(len(betas)), [f"{b / 1e9:g}" for b in betas], fontsize=7)
        ax.set_yticks(range(len(pumps)), [f"{p:g}" for p in pumps], fontsize=7)
        for i in range(len(pumps)):
            for j in range(len(betas)):
                ax.text(j, i, f"{v[i, j]:.3g}", ha="center", va="center", fontsize=5.5, color="w")
        inside_p = np.nonzero((pumps >= TRAIN_PUMP_RANGE[0]) & (pumps <= TRAIN_PUMP_RANGE[1]))[0]
        inside_b = np.nonzero((betas >= TRAIN_BULK_RANGE[0]) & (betas <= TRAIN_BULK_RANGE[1]))[0]
        if inside_p.size and inside_b.size:
            ax.add_patch(
                plt.Rectangle(
                    (inside_b[0] - 0.5, inside_p[0] - 0.5),
                    inside_b[-1] - inside_b[0] + 1,
                    inside_p[-1] - inside_p[0] + 1,
                    fill=False,
                    ls="--",
                    ec="w",
                    lw=1.2,
                )
            )
        ax.set_title(f"{n}: ITAE [rad s]", fontsize=9)
        ax.set_xlabel("bulk modulus [GPa]", fontsize=8)
        ax.set_ylabel("pump speed [rad/s]", fontsize=8)
    fig.colorbar(im, ax=axes[0].tolist(), shrink=0.8)
    fig.savefig(path, dpi=90, bbox_inches="tight")
    plt.close(fig)


def learning_curves(specs: list[ControllerSpec]) -> dict[str, Any]:
    """Evaluation returns against steps from each agent's ``evaluations.npz`` (EvalCallback)."""
    out: dict[str, Any] = {}
    for spec in specs:
        curves = []
        for p in spec.paths:
            f = Path(p).parent / "evaluations.npz"
            if f.is_file():
                with np.load(f) as d:
                    curves.append(
                        {
                            "run": Path(p).parent.name,
                            "timesteps": d["timesteps"].tolist(),
                            "mean_return": d["results"].mean(axis=1).tolist(),
                        }
                    )
        if curves:
            out[spec.name] = curves
    return out


def plot_learning_curves(curves: dict[str, Any], path: Path) -> None:
    """Mean evaluation return (held-out evaluation plants) against training steps, one line per seed."""
    plt = _plt()
    fig, axes = plt.subplots(1, max(len(curves), 1), figsize=(5 * max(len(curves), 1), 3.4), squeeze=False)
    for ax, (name, runs) in zip(axes[0], curves.items(), strict=False):
        for r, ls in zip(runs, ("-", "--", ":", "-.") * 4, strict=False):
            steps = np.asarray(r["timesteps"], dtype=float) / 1000.0
            ax.plot(steps, r["mean_return"], color=COLORS.get(name), ls=ls, lw=1.2, label=r["run"])
        ax.set_title(f"{name}: eval return, training reward (5 episodes)", fontsize=9)
        ax.set_xlabel("environment steps [thousands]")
        ax.set_ylabel("mean episode return")
        ax.legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(path, dpi=90)
    plt.close(fig)


# --------------------------------------------------------------------------- report
def _fmt(v: float, digits: int = 3) -> str:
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

    The issue's goal for an agent: lower ITAE and lower overshoot than the tuned PID on
    ``heldout_random``, ``pump_250`` and ``bulk_5e9``, without losing on ``nominal`` ("losing"
    here: ITAE more than 5 % above, or overshoot more than 1 percentage point above, the tuned PID).
    """
    by = {(r["controller"], r["scenario"]): r for r in results}
    lines: list[str] = []
    goal: dict[str, Any] = {}
    scenarios = [s for s in dict.fromkeys(r["scenario"] for r in results)]
    for rl in rl_names:
        wins, losses = [], []
        for sc in scenarios:
            a, b = by.get((rl, sc)), by.get((baseline, sc))
            if a is None or b is None:
                continue
            for k, label in (("itae", "ITAE"), ("overshoot_pct", "overshoot")):
                va, vb = a["metrics"].get(k, math.nan), b["metrics"].get(k, math.nan)
                if not (np.isfinite(va) and np.isfinite(vb)):
                    continue
                text = f"{label} on {sc} ({_fmt(va)} vs {_fmt(vb)})"
                if k == "overshoot_pct" and abs(va - vb) < 0.1:
                    continue  # both essentially equal (within 0.1 percentage point)
                (wins if va < vb else losses).append(text)
        ok = True
        reasons = []
        for sc in ("heldout_random", "pump_250", "bulk_5e9"):
            a, b = by.get((rl, sc)), by.get((baseline, sc))
            if a is None or b is None:
                ok = False
                reasons.append(f"{sc} missing")
                continue
            for k in ("itae", "overshoot_pct"):
                va, vb = a["metrics"][k], b["metrics"][k]
                if not (va < vb or (k == "overshoot_pct" and va <= vb + 1e-9)):
                    ok = False
                    reasons.append(f"{k} on {sc}: {_fmt(va)} >= {_fmt(vb)}")
        a, b = by.get((rl, "nominal")), by.get((baseline, "nominal"))
        if a is not None and b is not None:
            if a["metrics"]["itae"] > 1.05 * b["metrics"]["itae"]:
                ok = False
                reasons.append(f"nominal ITAE {_fmt(a['metrics']['itae'])} > 1.05 x {_fmt(b['metrics']['itae'])}")
            if a["metrics"]["overshoot_pct"] > b["metrics"]["overshoot_pct"] + 1.0:
                ok = False
                reasons.append(
                    f"nominal overshoot {_fmt(a['metrics']['overshoot_pct'])} % > "
                    f"{_fmt(b['metrics']['overshoot_pct'])} % + 1"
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


def versions() -> dict[str, str]:
    """Versions of the packages that determine a result (:func:`hydro_gym.provenance.versions`)."""
    from hydro_gym.provenance import versions as _versions

    return _versions()


def write_markdown(report: dict[str, Any], out: Path) -> None:
    """``benchmark.md`` from the report dict (every number comes from ``report``)."""
    res = report["results"]
    scen = report["scenarios"]
    ctrls = list(dict.fromkeys(r["controller"] for r in res))
    L = [
        "# HydroSpeed-v0 benchmark: PID against PPO and SAC",
        "",
        f"Generated by `{report['command']}` on {report['generated_utc']} in {report['wall_time_s']['total']:.0f} s. "
        "Every number below comes from `benchmark.json` beside this file.",
        "",
        "## Verdict",
        "",
        *report["verdict"],
        "",
        "How the agents were trained, and what else was tried to close the gaps (reward weights, a residual "
        "policy on the tuned PID, an ITAE-like reward term, budgets): `agents/README.md`.",
        "",
        "## Scenarios",
        "",
    ]
    for name, s in scen.items():
        L.append(f"- `{name}`: {s['description']} ({s['n_episodes']} episode(s)).")
    L += [
        "",
        "Controllers: " + ", ".join(f"`{c}`" for c in ctrls) + ". "
        "RL rows are the mean over agent seeds (and plants); `±` is the standard deviation over every "
        "episode (seeds x plants); `seed sd` is the standard deviation of the per-seed means. "
        f"`open_loop` is the constant {OPEN_LOOP_VOLTAGE:g} V step scored against its own steady-state "
        f"speed ({report['open_loop_reference']:.1f} rad/s). Units: ITAE [rad s], IAE [rad], overshoot [%], "
        "rise (10-90 %) and 2 % settling times [s], |steady-state error| [rad/s]; settling time averages the "
        "settled episodes only, `settled` is the fraction that settled.",
        "",
    ]
    for name in scen:
        rows = [r for r in res if r["scenario"] == name]
        if not rows:
            continue
        L += [
            f"### {name}",
            "",
            "| controller | n | " + " | ".join(TABLE_METRICS) + " | settled | seed sd (ITAE) |",
            "|---" * (len(TABLE_METRICS) + 4) + "|",
        ]
        for r in rows:
            cells = [
                f"{_fmt(r['metrics'].get(k, math.nan))} ± {_fmt(r['std'].get(k, math.nan), 2)}"
                if r["n"] > 1
                else _fmt(r["metrics"].get(k, math.nan))
                for k in TABLE_METRICS
            ]
            extra = ""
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
        L.append("")
    L += [
        "## Figures",
        "",
        "Step responses (first seed of each agent):",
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
            "Learning curves (EvalCallback: return of the deterministic policy on 5 randomised evaluation episodes "
            "per point, measured with the reward the agent was trained on, so PPO and SAC curves share a scale):",
            "",
            "![learning curves](learning_curves.png)",
            "",
        ]
    rob = report["robustness"]
    L += ["Robustness summary, ITAE [rad s] inside / outside the training box (mean over grid points):", ""]
    L += ["| controller | inside | outside | worst |", "|---|---|---|---|"]
    for n, s in rob["summary"].items():
        L.append(f"| {n} | {_fmt(s['inside'])} | {_fmt(s['outside'])} | {_fmt(s['worst'])} |")
    L += [
        "",
        "## Provenance",
        "",
        f"- Env: `{report['env']['id']}` (hydro_gym {report['versions']['hydro_gym']}), settings "
        f"`{json.dumps(report['env']['task_defaults'])}`.",
        f"- Held-out plants: seed {HELDOUT_SEED} (numpy `default_rng`), env seeds {HELDOUT_SEED}..; training "
        "uses seeds < 100 000.",
        "- Agents: " + "; ".join(f"{k}: {', '.join(v)}" for k, v in report["agents"].items()) + ".",
        "- Agent training (from each first seed's `run.json`; the benchmark itself uses the env defaults): "
        + "; ".join(f"{k}: `{json.dumps(v)}`" for k, v in report.get("agent_training", {}).items())
        + ".",
        f"- Versions: `{json.dumps(report['versions'])}`.",
        f"- Wall times [s]: `{json.dumps(report['wall_time_s'])}`.",
        "",
    ]
    (out / "benchmark.md").write_text("\n".join(L))


def run(
    ppo: list[str],
    sac: list[str],
    out: Path,
    n_plants: int = 100,
    grid: str = "full",
    controllers: list[str] | None = None,
    command: str = "",
    ppo_residual: list[str] | None = None,
) -> dict[str, Any]:
    """Run the whole benchmark and write benchmark.json, benchmark.md and the figures into ``out``."""
    t_start = time.time()
    out.mkdir(parents=True, exist_ok=True)
    scenarios = build_scenarios(n_plants)
    wanted = set(controllers) if controllers else set(CONTROLLERS)
    specs: list[ControllerSpec] = []
    if "open_loop" in wanted:
        specs.append(ControllerSpec("open_loop", [open_loop_factory()], ["10V"]))
    if "paper_pid" in wanted:
        specs.append(ControllerSpec("paper_pid", [paper_pid_factory()], ["paper"]))
    if "tuned_pid" in wanted:
        specs.append(ControllerSpec("tuned_pid", [tuned_pid_factory()], ["tuned"]))
    if "tuned_pid_robust" in wanted:
        specs.append(ControllerSpec("tuned_pid_robust", [tuned_pid_factory(robust=True)], ["tuned_robust"]))
    if ppo and "ppo" in wanted:
        specs.append(rl_spec("ppo", ppo))
    if sac and "sac" in wanted:
        specs.append(rl_spec("sac", sac))
    if ppo_residual and "ppo_residual" in wanted:
        specs.append(rl_spec("ppo_residual", ppo_residual))
    wall: dict[str, float] = {}
    results: list[dict[str, Any]] = []
    traces: dict[str, dict[str, dict[str, np.ndarray]]] = {}
    r_ol = open_loop_speed()
    for spec in specs:
        t0 = time.time()
        for sc in scenarios.values():
            if spec.name == "open_loop" and sc.name not in ("nominal", "load_pulses"):
                continue
            per_seed = []
            for k, fac in enumerate(spec.factories):
                series = run_episodes(fac, sc, reference_override=r_ol if spec.name == "open_loop" else None)
                per_seed.append([score(s, sc) for s in series])
                if k == 0 and sc.name != "heldout_random":
                    traces.setdefault(sc.name, {})[spec.name] = series[0]
            agg = aggregate(per_seed)
            results.append({"controller": spec.name, "scenario": sc.name, **agg})
        wall[spec.name] = round(time.time() - t0, 1)

    # robustness map: the nominal step over pump speed x bulk modulus
    t0 = time.time()
    pumps, betas = GRIDS[grid]
    grid_sc = Scenario(
        "grid",
        "nominal step over the grid",
        {"domain_randomization": False},
        [
            {
                "reference": NOMINAL_REFERENCE,
                "load_torque": 0.0,
                "initial_state": _rest(),
                "pump_speed": p,
                "bulk_modulus": b,
            }
            for p in pumps
            for b in betas
        ],
    )
    grid_sc.seeds = [HELDOUT_SEED + i for i in range(len(grid_sc.episodes))]
    rob: dict[str, Any] = {
        "pump_speed": list(pumps),
        "bulk_modulus": list(betas),
        "itae": {},
        "overshoot_pct": {},
        "summary": {},
    }
    inside = np.array([[in_training_box(p, b) for b in betas] for p in pumps])
    for spec in specs:
        if spec.name == "open_loop":
            continue
        mats = []
        overs = []
        for fac in spec.factories:
            ms = [score(s, grid_sc) for s in run_episodes(fac, grid_sc)]
            mats.append(np.array([m["itae"] for m in ms]).reshape(len(pumps), len(betas)))
            overs.append(np.array([m["overshoot_pct"] for m in ms]).reshape(len(pumps), len(betas)))
        itae = np.mean(mats, axis=0)
        rob["itae"][spec.name] = itae.tolist()
        rob["overshoot_pct"][spec.name] = np.mean(overs, axis=0).tolist()
        rob["summary"][spec.name] = {
            "inside": float(itae[inside].mean()) if inside.any() else math.nan,
            "outside": float(itae[~inside].mean()) if (~inside).any() else math.nan,
            "worst": float(itae.max()),
        }
    wall["robustness"] = round(time.time() - t0, 1)

    curves = learning_curves([s for s in specs if s.paths])
    plot_traces(traces, out / "traces.png")
    plot_robustness(rob, out / "robustness.png")
    if curves:
        plot_learning_curves(curves, out / "learning_curves.png")
    rl_names = [s.name for s in specs if s.name in RL_NAMES]
    lines, goal = verdict(results, rl_names)
    if any(s.name == "tuned_pid_robust" for s in specs):
        lines_r, goal_r = verdict(results, rl_names, baseline="tuned_pid_robust")
        lines += lines_r
        goal = {**goal, **{f"{k}_vs_tuned_pid_robust": v for k, v in goal_r.items()}}
    wall["total"] = round(time.time() - t_start, 1)

    from hydro_gym.envs.config import TaskConfig

    task = {k: v for k, v in dataclasses.asdict(TaskConfig()).items() if k != "params"}
    agents_info: dict[str, list[str]] = {}
    training: dict[str, Any] = {}
    for spec in specs:
        if spec.paths:
            agents_info[spec.name] = [_rel(p) for p in spec.paths]
            run_file = Path(spec.paths[0]).parent / "run.json"
            if run_file.is_file():
                run_info = json.loads(run_file.read_text())
                cfg = run_info.get("config", {})
                training[spec.name] = {
                    "env_kwargs": cfg.get("env_kwargs"),
                    "itae_weight": cfg.get("itae_weight"),
                    "num_timesteps": run_info.get("num_timesteps"),
                    "residual": run_info.get("residual"),
                }
    report = {
        "command": command or "python -m report",
        "generated_utc": time.strftime("%Y-%m-%d %H:%M:%S UTC", time.gmtime()),
        "env": {"id": ENV_ID, "task_defaults": task},
        "scenarios": {
            n: {
                "description": s.description,
                "n_episodes": len(s.episodes),
                "env_kwargs": s.env_kwargs,
                "seeds": s.seeds[:5] + (["..."] if len(s.seeds) > 5 else []),
                "plants": [
                    {k: v for k, v in e.items() if k in ("pump_speed", "bulk_modulus", "reference") and not callable(v)}
                    for e in s.episodes
                ],
            }
            for n, s in scenarios.items()
        },
        "nominal_reference": NOMINAL_REFERENCE,
        "open_loop_reference": r_ol,
        "heldout_seed": HELDOUT_SEED,
        "agents": agents_info,
        "agent_training": training,
        "results": results,
        "robustness": rob,
        "learning_curves": curves,
        "verdict": lines,
        "goal": goal,
        "versions": versions(),
        "wall_time_s": wall,
    }
    (out / "benchmark.json").write_text(json.dumps(report, indent=1, default=_json_default) + "\n")
    write_markdown(report, out)
    return report


def _rel(p: str | Path) -> str:
    """``p`` relative to the repository root when it lies inside it."""
    try:
        return str(Path(p).resolve().relative_to(ROOT))
    except ValueError:
        return str(p)


def _json_default(o: Any) -> Any:
    if isinstance(o, (np.floating, np.integer)):
        return o.item()
    if isinstance(o, np.ndarray):
        return o.tolist()
    return str(o)


def default_agents(algo: str) -> list[str]:
    """The shipped agents: ``agents/pretrained/<algo>_seed*/model.zip``."""
    return sorted(glob.glob(str(ROOT / "agents" / "pretrained" / f"{algo}_seed*" / "model.zip")))


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--ppo", nargs="*", default=None, help="PPO model zips (default: agents/pretrained/ppo_seed*)")
    parser.add_argument("--sac", nargs="*", default=None, help="SAC model zips (default: agents/pretrained/sac_seed*)")
    parser.add_argument(
        "--ppo-residual",
        nargs="*",
        default=None,
        help="residual PPO model zips (default: agents/pretrained/ppo_residual_seed*)",
    )
    parser.add_argument("--out", default=str(ROOT / "reports"), help="output directory (default: reports/)")
    parser.add_argument("--n-plants", type=int, default=100, help="held-out plants (default: 100)")
    parser.add_argument("--grid", choices=sorted(GRIDS), default="full", help="robustness grid (default: full 6x6)")
    parser.add_argument("--controllers", nargs="*", default=None, help="only these controllers")
    a = parser.parse_args(argv)
    ppo = default_agents("ppo") if a.ppo is None else a.ppo
    sac = default_agents("sac") if a.sac is None else a.sac
    cmd = "python -m report" + ("" if argv is None else " " + " ".join(argv))
    if argv is None:
        cmd = "python -m report " + " ".join(sys.argv[1:])
    ppo_res = default_agents("ppo_residual") if a.ppo_residual is None else a.ppo_residual
    rep = run(
        ppo,
        sac,
        Path(a.out),
        n_plants=a.n_plants,
        grid=a.grid,
        controllers=a.controllers,
        command=cmd.strip(),
        ppo_residual=ppo_res,
    )
    print("\n".join(rep["verdict"]))
    print(f"wrote {Path(a.out) / 'benchmark.md'} in {rep['wall_time_s']['total']:.0f} s", file=sys.stderr)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
