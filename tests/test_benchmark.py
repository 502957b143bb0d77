"""The report: aggregation, the verdict and its thresholds, ratios, the cache, the figures, and small
end-to-end reports (slow) on the shipped agents, on one agent (report_for_agent) and on a partial set."""

from __future__ import annotations

import dataclasses
import json
import math
import shutil
from pathlib import Path

import numpy as np
import pytest

from hydro_gym.benchmark.suites import Suite, build_suites
from report import run as R
from report import verdict as V
from report import write as W
from report.__main__ import main
from report.registry import PRETRAINED, REGISTRY

SCENARIOS = ("nominal", "load_pulses", "reversal", "pump_250", "bulk_5e9", "heldout", "load")
REQUIRED_METRICS = ("itae", "iae", "overshoot_pct", "rise_time_s", "settling_time_s", "steady_state_error")
EFFORT = ("rms_action_change", "voltage_total_variation", "rms_voltage", "peak_current", "controller_ms_per_step")


def test_aggregate_means_seed_spread_and_worst() -> None:
    per_seed = [
        [{"itae": 1.0, "settling_time_s": math.nan}, {"itae": 3.0, "settling_time_s": 0.2}],
        [{"itae": 5.0, "settling_time_s": 0.4}, {"itae": 7.0, "settling_time_s": 0.6}],
    ]
    agg = R.aggregate(per_seed)
    assert agg["n"] == 4 and agg["n_seeds"] == 2
    assert agg["metrics"]["itae"] == pytest.approx(4.0, abs=1e-12)
    assert agg["std"]["itae"] == pytest.approx(np.std([1, 3, 5, 7]), abs=1e-12)
    assert agg["std_over_seeds"]["itae"] == pytest.approx(2.0, abs=1e-12)  # seed means 2 and 6
    assert agg["metrics"]["settling_time_s"] == pytest.approx(0.4, abs=1e-12)  # NaN (not settled) skipped
    assert agg["worst"]["itae"] == 7.0


def _row(ctrl: str, sc: str, itae: float, os_: float, family: str = "", **extra: float) -> dict:
    return {
        "controller": ctrl,
        "family": family,
        "scenario": sc,
        "metrics": {"itae": itae, "overshoot_pct": os_, **extra},
        "n": 4,
    }


def test_targets_are_checked_from_the_numbers() -> None:
    """Each target resolves its row (a name, or a family's best on the headline scenario), its bound (a number
    or a factor of another row's value) and compares; a target whose rows are missing is left out."""
    rows = [
        _row("tuned_pid_robust", "heldout", 1.7, 19.0, "pid", rms_action_change=0.002),
        _row("mpc_adaptive", "heldout", 0.024, 0.4, "mpc", settled=1.0),
        _row("ppo", "heldout", 0.07, 0.9, "rl", rms_action_change=0.01),
        _row("sac", "heldout", 0.15, 0.5, "rl", rms_action_change=0.04),
        _row("ppo", "nominal", 0.5, 0.0, "rl"),
        _row("tuned_pid_robust", "nominal", 1.8, 8.0, "pid"),
    ]
    rows[1]["worst"] = {"overshoot_pct": 2.0}
    checks = V.check(rows)
    by = {(c["who"], c["scenario"], c["metric"]): c for c in checks}
    rl_itae = [c for c in checks if c["who"] == "best:rl" and c["metric"] == "itae" and c["scenario"] == "heldout"]
    assert [c["controller"] for c in rl_itae] == ["ppo", "ppo"]  # the best pure policy: ppo, not sac
    beat_pid, near_mpc = rl_itae
    assert beat_pid["bound"] == pytest.approx(1.7) and beat_pid["met"]
    assert near_mpc["bound"] == pytest.approx(0.072) and near_mpc["met"]  # 0.07 <= 3 x 0.024
    assert by[("best:rl", "nominal", "itae")]["met"]
    assert by[("mpc_adaptive", "heldout", "worst:overshoot_pct")]["value"] == 2.0
    sac = by[("sac", "heldout", "itae")]
    assert sac["bound"] == pytest.approx(0.14) and not sac["met"]  # 0.15 > 2 x 0.07
    assert not by[("sac", "heldout", "rms_action_change")]["met"]
    assert ("mpc_oracle", "heldout", "itae") not in by  # no oracle row: no oracle target
    assert ("best:hybrid", "heldout", "itae") not in by
    assert ("sac", "load", "recovered") not in by
    rows[2]["metrics"]["itae"] = 0.073  # just above 3 x mpc_adaptive (ppo stays the best policy)
    again = [c for c in V.check(rows) if c["who"] == "best:rl" and c["metric"] == "itae"]
    assert [c["met"] for c in again] == [True, True, False]  # beats the PID here and on nominal, not near the MPC
    table = V.verdict_table(V.check(rows))
    assert table[0].startswith("| target |") and len(table) == 2 + len(V.check(rows))
    assert any("**NOT met**" in line and "`ppo`" in line for line in table)
    with pytest.raises(ValueError, match="op must be"):
        V.Target("x", "nominal", "itae", "==", 1.0)


def test_a_target_for_all_rows_and_a_bound_on_another_suite() -> None:
    """``all`` checks every row on the suite; ``Relative(..., scenario=...)`` reads its bound on another suite."""
    rows = [
        _row("mpc_adaptive", "heldout", 0.02, 0.4, "mpc"),
        _row("mpc_adaptive", "noisy", 0.05, 0.4, "mpc", rms_error_settled=0.4),
        _row("mpc_adaptive", "delayed", 0.1, 2.0, "mpc", limit_cycle=0.0),
        _row("ppo", "delayed", 0.9, 20.0, "rl", limit_cycle=0.3),
        _row("ppo", "heldout", 0.5, 1.0, "rl"),
    ]
    targets = (
        V.Target("all", "delayed", "limit_cycle", "<=", 0.0, "no limit cycle"),
        V.Target("mpc_adaptive", "noisy", "itae", "<=", V.Relative("mpc_adaptive", 3.0, "heldout"), "noisy"),
    )
    checks = V.check(rows, targets)
    assert [(c["controller"], c["met"]) for c in checks[:2]] == [("mpc_adaptive", True), ("ppo", False)]
    assert checks[2]["bound"] == pytest.approx(0.06) and checks[2]["met"]  # 0.05 <= 3 x 0.02 on heldout
    assert "on heldout" in checks[2]["bound_text"]
    rows[1]["metrics"]["itae"] = 0.07
    assert not V.check(rows, targets)[2]["met"]


def test_verdict_names_chatter_and_limit_cycles() -> None:
    rows = [
        _row("calm", "heldout", 1.0, 1.0, "pid", rms_action_change=0.05),  # at the threshold: not chatter
        _row("dither", "heldout", 1.0, 1.0, "rl", rms_action_change=0.051),
        _row("calm", "load", 1.0, 1.0, "pid", rms_action_change=0.0, limit_cycle=0.0),
        _row("cycler", "load", 1.0, 1.0, "pid", rms_action_change=0.0, limit_cycle=0.25),
    ]
    lines = V.effort_lines(rows) + V.ceiling_lines(rows)
    chatter = next(line for line in lines if "Chattering" in line)
    cycles = next(line for line in lines if "Limit cycles" in line)
    assert "`dither` on heldout (0.051)" in chatter and "calm" not in chatter
    assert "`cycler` on load (25 % of 4 episodes)" in cycles and "calm" not in cycles
    assert any("Ceiling**: not measured" in line for line in lines)


def test_ceiling_ratios_and_the_families_best(monkeypatch: pytest.MonkeyPatch) -> None:
    pid = REGISTRY["tuned_pid_robust"]
    monkeypatch.setitem(REGISTRY, "mpc_oracle", dataclasses.replace(pid, name="mpc_oracle", family="mpc", ceiling=True))
    monkeypatch.setitem(REGISTRY, "mpc_adaptive", dataclasses.replace(pid, name="mpc_adaptive", family="mpc"))
    rows = []
    for sc, k in (("heldout", 1.0), ("load", 2.0)):
        rows += [
            _row("mpc_oracle", sc, 0.02 * k, 0.0, "mpc"),
            _row("mpc_adaptive", sc, 0.04 * k, 0.0, "mpc"),
            _row("tuned_pid_robust", sc, 2.0 * k, 1.0, "pid"),
            _row("paper_pid", sc, 9.0 * k, 1.0, "pid"),
            _row("ppo", sc, 1.0 * k, 1.0, "rl"),
        ]
    R._add_ratios(rows)
    by = {(r["controller"], r["scenario"]): r for r in rows}
    assert by[("tuned_pid_robust", "heldout")]["ceiling_ratio"] == pytest.approx(100.0, rel=1e-12)
    assert by[("tuned_pid_robust", "load")]["ratio_to_mpc_adaptive"] == pytest.approx(50.0, rel=1e-12)
    assert by[("mpc_oracle", "load")]["ceiling_ratio"] == pytest.approx(1.0, rel=1e-12)
    lines = V.ceiling_lines(rows)
    best_pid = next(line for line in lines if line.startswith("- **Best pid**"))
    assert "`tuned_pid_robust`" in best_pid and "100 x the ceiling" in best_pid and "50 x mpc_adaptive" in best_pid
    assert any(line.startswith("- **Best rl** (`ppo`") and "50 x the ceiling" in line for line in lines)


def test_cache_key_reads_only_the_modules_a_controller_imports(tmp_path: Path) -> None:
    """The controller part of a cache key: its module and the package modules it imports, transitively."""
    pkg = tmp_path / "pkgx"
    pkg.mkdir()
    (pkg / "__init__.py").write_text("from pkgx.b import B\n")
    (pkg / "a.py").write_text("import math\nfrom pkgx import b\nfrom . import c\n")
    (pkg / "b.py").write_text("from pkgx.d import x\nB = 1\n")
    (pkg / "c.py").write_text("")
    (pkg / "d.py").write_text("x = 1\n")
    (pkg / "e.py").write_text("from pkgx import B\n")  # a name of the package: its __init__
    (pkg / "other.py").write_text("")
    names = [p.name for p in R._module_closure(pkg / "a.py")]
    assert names == ["a.py", "b.py", "c.py", "d.py"]
    assert [p.name for p in R._module_closure(pkg / "e.py")] == ["__init__.py", "b.py", "d.py", "e.py"]
    # the MPC's rows depend on baselines/mpc.py and the modules it is made of (estimator, identifier, cost, candidates,
    # tuning)
    from baselines import mpc

    closure = [p.name for p in R._module_closure(Path(mpc.__file__))]
    assert closure == ["estimator.py", "identifier.py", "mpc.py", "mpc_candidates.py", "mpc_cost.py", "mpc_tuning.py"]


def test_cache_hits_and_misses(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    slow = dataclasses.replace(REGISTRY["tuned_pid_robust"], name="slow_pid", family="mpc", cached=True)
    sc = build_suites({"heldout": 2, "load": 0})["heldout"]
    first, s0 = R._rows(slow, 0, sc, None, tmp_path)
    assert len(list(tmp_path.glob("*.json"))) == 1

    def no_rollout(*args: object, **kwargs: object) -> None:
        raise AssertionError("the cached row was recomputed")

    with monkeypatch.context() as m:
        m.setattr(R, "run_suite", no_rollout)
        again, s1 = R._rows(slow, 0, sc, None, tmp_path)  # a hit: no rollout
    assert json.dumps(again) == json.dumps(first) and np.array_equal(s0["motor_speed"], s1["motor_speed"])
    # any change of plant, reference, seed, env setting or controller is a different key
    key = R.cache_key(slow, 0, sc)
    changed_plant = dataclasses.replace(sc, episodes=[{**sc.episodes[0], "pump_speed": 201.0}, sc.episodes[1]])
    changed_env = dataclasses.replace(sc, env_kwargs={**sc.env_kwargs, "max_current": 2.5})
    other = dataclasses.replace(slow, name="other")
    for k in (
        R.cache_key(slow, 1, sc),
        R.cache_key(slow, 0, changed_plant),
        R.cache_key(slow, 0, changed_env),
        R.cache_key(other, 0, sc),
        R.cache_key(slow, 0, sc, reference_override=10.0),
    ):
        assert k != key
    assert R.cache_key(slow, 0, sc) == key  # and stable
    # the scoring is part of the key: the package's code (its metric thresholds), or the scoring functions' source
    with monkeypatch.context() as m:
        m.setattr(R, "_plant_code_digest", lambda: "another hydro_gym")
        assert R.cache_key(slow, 0, sc) != key
    with monkeypatch.context() as m:
        m.setattr(R, "_SCORING_SOURCE", R._SCORING_SOURCE.replace("recovered", "recovered!"))
        assert R.cache_key(slow, 0, sc) != key
    assert "def score(" in R._SCORING_SOURCE and "def run_suite(" in R._SCORING_SOURCE
    # code of the module that scores nothing (figures, learning curves) is not
    with monkeypatch.context() as m:
        m.setattr(R, "learning_curves", lambda entries: {})
        assert R.cache_key(slow, 0, sc) == key
    # a callable profile is hashed by its values at the control instants
    lp = build_suites({"heldout": 1, "load": 0})["load_pulses"]
    lp2 = dataclasses.replace(
        lp, episodes=[{**lp.episodes[0], "load_torque": lambda t: 5.0 if 2.0 <= t < 3.0 else 0.0}]
    )
    assert R.cache_key(slow, 0, lp) != R.cache_key(slow, 0, lp2)
    # not cached without a cache folder (--no-cache): recomputed
    with monkeypatch.context() as m:
        m.setattr(R, "run_suite", no_rollout)
        with pytest.raises(AssertionError, match="recomputed"):
            R._rows(slow, 0, sc, None, None)


def test_traces_figure_has_a_voltage_panel_per_controller(tmp_path: Path) -> None:
    t = np.linspace(0.0, 1.0, 11)
    s = {"time": t, "motor_speed": t, "reference": np.ones_like(t), "voltage": 24.0 * np.sign(np.sin(9 * t))}
    traces = {"nominal": {"a": s, "b": s, "c": s}, "reversal": {"a": s, "c": s}}
    drawn = W.plot_traces(traces, {"a": "pid", "b": "rl", "c": "mpc"}, tmp_path / "t.png")
    assert drawn[(0, 0)] == ["a", "b", "c"]  # speeds together
    assert drawn[(1, 0)] == ["a"] and drawn[(2, 0)] == ["b"] and drawn[(3, 0)] == ["c"]  # one voltage each
    assert drawn[(3, 1)] == ["c"] and (2, 1) not in drawn
    assert (tmp_path / "t.png").stat().st_size > 0


def test_title_names_what_is_in_the_report() -> None:
    t = W.title_for({"pid": ["tuned_pid"], "mpc": [], "rl": ["ppo", "sac"], "hybrid": []})
    assert t == "HydroSpeed benchmark: PID (tuned_pid) against RL (ppo, sac)"
    assert "SAC" not in W.title_for({"pid": ["tuned_pid"], "rl": ["ppo"]}).upper().replace("(PPO)", "")
    assert W.title_for({"pid": ["tuned_pid"], "mpc": ["mpc_oracle"], "rl": ["ppo"]}).endswith(
        "PID (tuned_pid), MPC (mpc_oracle) against RL (ppo)"
    )


def test_effort_metrics_on_every_row() -> None:
    sc = Suite("tiny", "a 0.2 s step", {"domain_randomization": False, "episode_seconds": 0.2}, [{"reference": 30.0}])
    sc.seeds = [1]
    ms, _ = R._rows(REGISTRY["tuned_pid_robust"], 0, sc, None, None)
    for k in EFFORT:
        assert np.isfinite(ms[0][k]), k


@pytest.mark.slow
def test_report_on_the_shipped_agents(tmp_path: Path) -> None:
    # every registered controller but the MPCs (their end-to-end test is below, on its own budget)
    agents = ("ppo", "sac", "ppo_residual_trim")
    ctrls = [n for n in REGISTRY if REGISTRY[n].family != "mpc"] + list(agents)
    argv = ["--n-plants", "3", "--n-load-plants", "2", "--grid", "small", "--out", str(tmp_path), "--no-cache"]
    assert main([*argv, "--controllers", *ctrls]) == 0
    for name in ("benchmark.md", "benchmark.json", "traces.png", "robustness.png", "learning_curves.png"):
        assert (tmp_path / name).stat().st_size > 0, name
    rep = json.loads((tmp_path / "benchmark.json").read_text())
    rows = {(r["controller"], r["scenario"]): r for r in rep["results"]}
    pids = ("paper_pid", "tuned_pid_robust", "tuned_pid_fc", "lqi_adaptive")
    family = {"ppo": "rl", "sac": "rl", "ppo_residual_trim": "hybrid"}
    for ctrl in (*pids, *agents):
        for sc in SCENARIOS:
            r = rows[(ctrl, sc)]
            assert set(REQUIRED_METRICS) <= set(r["metrics"]) and set(EFFORT) <= set(r["metrics"]), (ctrl, sc)
            assert np.isfinite(r["metrics"]["itae"]) and r["metrics"]["itae"] >= 0.0
            assert r["family"] == family.get(ctrl, "pid")
        assert {"max_dip", "recovery_time_s", "recovered", "limit_cycle"} <= set(rows[(ctrl, "load")]["metrics"])
    assert rows[("ppo", "heldout")]["n"] == 3 * 3  # seeds x plants
    assert rows[("ppo", "nominal")]["n_seeds"] == 3
    assert rows[("tuned_pid_robust", "heldout")]["n"] == 3
    assert set(rep["robustness"]["itae"]) == {*pids, *agents}
    assert np.array(rep["robustness"]["itae"]["ppo"]).shape == (3, 3)
    assert rep["agent_seeds"]["ppo"] == {"seeds": [0, 1, 2], "manifest_seeds": [0, 1, 2], "missing": []}
    md = (tmp_path / "benchmark.md").read_text()
    assert md.startswith(
        "# HydroSpeed benchmark: PID (paper_pid, tuned_pid_robust, tuned_pid_fc, lqi_adaptive) against "
        "RL (ppo, sac) and hybrid (ppo_residual_trim)"
    )
    assert "## Verdict" in md


@pytest.mark.slow
def test_report_for_one_agent_holds_that_agent_and_the_baselines_only(tmp_path: Path) -> None:
    run = tmp_path / "my_run"
    shutil.copytree(Path(__file__).parent / "fixtures" / "ppo_residual_v0", run)
    pids = [n for n in REGISTRY if REGISTRY[n].family == "pid"]
    rep = R.report_for_agent(run, tmp_path / "out", n_plants=2, grid="small", n_load_plants=1, baselines=pids)
    ctrls = {r["controller"] for r in rep["results"]}
    assert ctrls == set(pids) | {"ppo_residual"}  # labelled from run.json; no shipped agent
    assert rep["agents"] == {"ppo_residual": [str(run / "model.zip")]}
    md = (tmp_path / "out" / "benchmark.md").read_text()
    assert md.splitlines()[0] == f"# HydroSpeed: the trained ppo_residual agent ({run}) against the baselines"
    assert "`sac`" not in md and "`ppo`" not in md and "SAC vs" not in md and "PPO vs" not in md


@pytest.mark.slow
def test_partial_report_says_which_seeds(tmp_path: Path) -> None:
    root = tmp_path / "pretrained"
    root.mkdir()
    shutil.copytree(PRETRAINED / "sac_seed2", root / "sac_seed2")
    sac = {"seeds": [0, 2], "folder": "sac_seed{seed}", "kind": "sac_residual"}
    (root / "manifest.json").write_text(json.dumps({"agents": {"sac": sac}}))
    argv = ["--pretrained", str(root), "--controllers", "tuned_pid_robust", "sac", "--n-plants", "2"]
    argv += ["--n-load-plants", "0"]
    argv += ["--grid", "small", "--out", str(tmp_path / "out")]
    assert main(argv) == 2
    assert main([*argv, "--allow-partial"]) == 0
    rep = json.loads((tmp_path / "out" / "benchmark.json").read_text())
    assert rep["agent_seeds"]["sac"] == {"seeds": [2], "manifest_seeds": [0, 2], "missing": [0]}
    md = (tmp_path / "out" / "benchmark.md").read_text()
    assert "`sac` on seeds [2] of the manifest's [0, 2] (missing [0])" in md
    assert {r["controller"] for r in rep["results"]} == {"tuned_pid_robust", "sac"}


@pytest.mark.slow
def test_report_with_the_mpc_rows_and_the_ceiling(tmp_path: Path) -> None:
    # the model-based rows end to end on a tiny budget, not cached: family, ceiling ratios, in the map
    argv = ["--n-plants", "2", "--n-load-plants", "1", "--grid", "small", "--out", str(tmp_path), "--no-cache"]
    assert main([*argv, "--controllers", "tuned_pid_robust", "mpc_oracle", "mpc_adaptive"]) == 0
    rep = json.loads((tmp_path / "benchmark.json").read_text())
    rows = {(r["controller"], r["scenario"]): r for r in rep["results"]}
    assert rows[("mpc_oracle", "heldout")]["family"] == "mpc"
    assert rows[("mpc_oracle", "heldout")]["ceiling_ratio"] == pytest.approx(1.0)
    pid = rows[("tuned_pid_robust", "heldout")]
    assert pid["ceiling_ratio"] == pytest.approx(
        pid["metrics"]["itae"] / rows[("mpc_oracle", "heldout")]["metrics"]["itae"], rel=1e-9
    )
    assert "mpc_adaptive" in rep["robustness"]["itae"] and "mpc_oracle" not in rep["robustness"]["itae"]


def test_the_mpc_targets_by_hand() -> None:
    def row(c, sc, worst=None, **m):
        return {"controller": c, "family": "mpc", "scenario": sc, "n": 100, "metrics": m, "worst": worst or {}}

    rows = [
        row("mpc_adaptive", "heldout", {"overshoot_pct": 4.0}, itae=0.024, overshoot_pct=0.5, settled=1.0),
        row("mpc_oracle", "heldout", {"overshoot_pct": 3.0}, itae=0.0199, overshoot_pct=0.9, settled=1.0),
    ]
    checks = V.check(rows)
    assert len(checks) == 5 and all(c["met"] for c in checks)
    rows[0]["worst"]["overshoot_pct"] = 6.1
    rows[1]["metrics"]["itae"] = 0.0201
    missed = {(c["controller"], c["metric"]) for c in V.check(rows) if not c["met"]}
    assert missed == {("mpc_adaptive", "worst:overshoot_pct"), ("mpc_oracle", "itae")}
