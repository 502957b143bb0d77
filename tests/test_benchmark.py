"""The benchmark report generator: scenarios, the batched rollout, aggregation, the verdict, and a
small end-to-end report on the shipped agents."""

from __future__ import annotations

import json
import math
import sys
from pathlib import Path

import numpy as np
import pytest

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from report import benchmark as B  # noqa: E402

SCENARIOS = ("nominal", "load_pulses", "reversal", "pump_250", "bulk_5e9", "heldout_random")
REQUIRED_METRICS = ("itae", "iae", "overshoot_pct", "rise_time_s", "settling_time_s", "steady_state_error")


def test_heldout_plants_are_reproducible_in_range_and_unseen() -> None:
    a, b = B.heldout_plants(50), B.heldout_plants(50)
    assert a == b  # same seed, same plants (exact)
    assert len(a) == 50
    for p in a:
        assert B.TRAIN_PUMP_RANGE[0] <= p["pump_speed"] <= B.TRAIN_PUMP_RANGE[1]
        assert B.TRAIN_BULK_RANGE[0] <= p["bulk_modulus"] <= B.TRAIN_BULK_RANGE[1]
        assert 20.0 <= abs(p["reference"]) <= 80.0
    sc = B.build_scenarios(7)
    assert [s for s in sc] == list(SCENARIOS)
    assert len(sc["heldout_random"].episodes) == 7
    # train.py seeds its plants with seed + i and seed + 10000 + i for small seeds: far below these.
    assert min(sc["heldout_random"].seeds) >= 100_000
    assert B.fig9_load(2.5) == 5.0 and B.fig9_load(6.5) == -5.0 and B.fig9_load(4.0) == 0.0


def test_batched_rollout_equals_the_single_env_rollout() -> None:
    from hydro_gym.controllers import rollout
    from hydro_gym.envs import make

    sc = B.build_scenarios(2)["heldout_random"]
    factory = B.tuned_pid_factory()
    batched = B.run_episodes(factory, sc)
    for k, (opts, seed) in enumerate(zip(sc.episodes, sc.seeds, strict=True)):
        single = rollout(make(B.ENV_ID, **sc.env_kwargs), factory(), seed=seed, options=opts)
        for key in ("time", "motor_speed", "voltage", "reference"):
            np.testing.assert_allclose(batched[k][key], single[key], rtol=0, atol=1e-9, err_msg=key)


def test_aggregate_means_and_seed_spread() -> None:
    per_seed = [
        [{"itae": 1.0, "settling_time_s": math.nan}, {"itae": 3.0, "settling_time_s": 0.2}],
        [{"itae": 5.0, "settling_time_s": 0.4}, {"itae": 7.0, "settling_time_s": 0.6}],
    ]
    agg = B.aggregate(per_seed)
    assert agg["n"] == 4 and agg["n_seeds"] == 2
    assert agg["metrics"]["itae"] == pytest.approx(4.0, abs=1e-12)
    assert agg["std"]["itae"] == pytest.approx(np.std([1, 3, 5, 7]), abs=1e-12)
    assert agg["std_over_seeds"]["itae"] == pytest.approx(2.0, abs=1e-12)  # seed means 2 and 6
    assert agg["metrics"]["settling_time_s"] == pytest.approx(0.4, abs=1e-12)  # NaN (not settled) skipped


def _row(ctrl: str, sc: str, itae: float, os_: float) -> dict:
    return {"controller": ctrl, "scenario": sc, "metrics": {"itae": itae, "overshoot_pct": os_}, "n": 1}


def test_verdict_follows_the_numbers() -> None:
    rows = []
    for sc in ("nominal", "heldout_random", "pump_250", "bulk_5e9"):
        rows += [_row("tuned_pid", sc, 1.0, 5.0), _row("ppo", sc, 0.5, 1.0), _row("sac", sc, 2.0, 1.0)]
    lines, goal = B.verdict(rows, ["ppo", "sac"])
    assert goal["ppo"]["met"] is True
    assert goal["sac"]["met"] is False and any("itae" in r for r in goal["sac"]["reasons"])
    assert any("PPO" in line and "MET" in line for line in lines)
    # Losing on nominal alone (ITAE 10 % worse) breaks the goal.
    rows = [r for r in rows if not (r["controller"] == "ppo" and r["scenario"] == "nominal")]
    rows.append(_row("ppo", "nominal", 1.1, 1.0))
    _, goal = B.verdict(rows, ["ppo"])
    assert goal["ppo"]["met"] is False and "nominal" in goal["ppo"]["reasons"][0]


@pytest.mark.slow
def test_report_on_the_shipped_agents(tmp_path: Path) -> None:
    ppo, sac = B.default_agents("ppo"), B.default_agents("sac")
    assert len(ppo) >= 3 and len(sac) >= 3, "agents/pretrained must hold >= 3 seeds of each"
    assert B.main(["--n-plants", "3", "--grid", "small", "--out", str(tmp_path)]) == 0
    for name in ("benchmark.md", "benchmark.json", "traces.png", "robustness.png", "learning_curves.png"):
        assert (tmp_path / name).stat().st_size > 0, name
    rep = json.loads((tmp_path / "benchmark.json").read_text())
    rows = {(r["controller"], r["scenario"]): r for r in rep["results"]}
    for ctrl in ("paper_pid", "tuned_pid", "tuned_pid_robust", "ppo", "sac"):
        for sc in SCENARIOS:
            r = rows[(ctrl, sc)]
            assert set(REQUIRED_METRICS) <= set(r["metrics"]), (ctrl, sc)
            assert np.isfinite(r["metrics"]["itae"]) and r["metrics"]["itae"] >= 0.0
    assert rows[("ppo", "heldout_random")]["n"] == 3 * len(ppo)  # seeds x plants
    assert rows[("ppo", "nominal")]["n_seeds"] == len(ppo)
    assert rows[("tuned_pid", "heldout_random")]["n"] == 3
    assert ("open_loop", "nominal") in rows and ("open_loop", "reversal") not in rows
    expected = {"paper_pid", "tuned_pid", "tuned_pid_robust", "ppo", "sac", "ppo_residual"}
    assert set(rep["robustness"]["itae"]) == expected
    assert np.array(rep["robustness"]["itae"]["ppo"]).shape == (3, 3)
    md = (tmp_path / "benchmark.md").read_text()
    assert "## Verdict" in md and "PPO vs tuned_pid**" in md and "SAC vs tuned_pid**" in md
    assert "PPO vs tuned_pid_robust**" in md and "SAC vs tuned_pid_robust**" in md
