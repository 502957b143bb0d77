"""hydro_gym.benchmark.suites: the held-out and load plants come from TaskConfig's box, the load pulse as specified."""

from __future__ import annotations

import math

import numpy as np
import pytest

from baselines.pid import CascadePID
from baselines.tune import GAINS_PATH, load_tuned_gains
from hydro_gym.benchmark import suites as S
from hydro_gym.benchmark.scoring import run_suite, score
from hydro_gym.envs import TaskConfig

SCENARIOS = (
    "nominal",
    "load_pulses",
    "reversal",
    "pump_250",
    "bulk_5e9",
    "listing_nominal",
    "heldout",
    "load",
    "tracking",
    "out_of_box",
    "noisy",
    "delayed",
    "drift",
    "sine",
    "real_drive",
)


def test_heldout_box_is_taskconfigs_box() -> None:
    cfg = TaskConfig()
    plants = S.heldout_plants(2000)
    assert plants == S.heldout_plants(2000)  # reproducible (exact)
    for key, (lo, hi) in (("pump_speed", cfg.pump_speed_range), ("bulk_modulus", cfg.bulk_modulus_range)):
        v = np.array([p[key] for p in plants])
        # inside the env's box and filling it: 2000 uniform draws come within 0.5 % of both ends
        assert v.min() >= lo and v.max() <= hi, key
        assert v.min() - lo < 0.005 * (hi - lo) and hi - v.max() < 0.005 * (hi - lo), key
    ref = np.abs([p["reference"] for p in plants])
    lo, hi = cfg.reference_range
    assert (
        ref.min() >= lo
        and ref.max() <= hi
        and ref.min() - lo < 0.005 * (hi - lo)
        and hi - ref.max() < 0.005 * (hi - lo)
    )


def test_a_changed_env_box_moves_every_report_plant(monkeypatch: pytest.MonkeyPatch) -> None:
    """No restated box: change TaskConfig's default box and the held-out and load plants follow."""
    box = {"pump_speed_range": (100.0, 110.0), "bulk_modulus_range": (7.0e9, 7.5e9), "reference_range": (33.0, 34.0)}
    monkeypatch.setattr(S, "TaskConfig", lambda **kw: TaskConfig(**{**box, **kw}))
    sc = S.build_suites({"heldout": 20, "load": 20})
    for name in ("heldout", "load"):
        for e in sc[name].episodes:
            assert 100.0 <= e["pump_speed"] <= 110.0 and 7.0e9 <= e["bulk_modulus"] <= 7.5e9, name
    assert all(33.0 <= abs(e["reference"]) <= 34.0 for e in sc["heldout"].episodes)
    assert S.in_training_box(105.0, 7.2e9) and not S.in_training_box(200.0, 2e9)


def test_scenario_list_and_seeds() -> None:
    sc = S.build_suites({"heldout": 7})
    assert list(sc) == list(SCENARIOS)
    assert len(sc["heldout"].episodes) == 7
    assert len(sc["load"].episodes) == S.DEFAULT_SIZES["load"] >= 50
    # train.py seeds its plants with seed + i and seed + 10000 + i for small seeds: far below these.
    assert min(sc["heldout"].seeds) >= 100_000 and min(sc["load"].seeds) >= 100_000
    assert not set(sc["heldout"].seeds) & set(sc["load"].seeds)
    assert S.FIG9_LOAD(2.5) == 5.0 and S.FIG9_LOAD(6.5) == -5.0 and S.FIG9_LOAD(4.0) == 0.0
    assert sc["listing_nominal"].env_kwargs["plant_model"] == "listing"  # the paper's own model
    # the tracking references move (staircase and ramp) and the out-of-box plants lie outside the box
    cfg = TaskConfig()
    refs = [e["reference"] for e in sc["tracking"].episodes]
    assert {type(r).__name__ for r in refs} == {"Staircase", "Ramp"} and all(r(0.0) != r(3.5) for r in refs[1::2])
    # the real-drive suites: heldout's episodes through the sensors, or with delays the controller is not told of
    from hydro_gym.conditions import Conditions
    from hydro_gym.envs.config import SENSORS

    assert sc["noisy"].episodes[:7] == sc["heldout"].episodes and sc["noisy"].config.conditions == SENSORS
    assert sc["noisy"].controller_config.conditions == SENSORS  # the controller is built for its sensors
    assert sc["delayed"].config.conditions == S.DELAYS and sc["delayed"].controller_config.conditions == Conditions()
    assert sc["drift"].config.conditions.drifts and sc["drift"].pulse_metrics
    assert all(isinstance(e["reference"], S.Sine) for e in sc["sine"].episodes)
    assert len({s.digest() for s in sc.values()}) == len(sc)  # what differs only in conditions hashes apart
    for e in sc["out_of_box"].episodes:
        assert not S.in_training_box(e["pump_speed"], e["bulk_modulus"], cfg)
        assert not cfg.pump_speed_range[0] <= e["pump_speed"] <= cfg.pump_speed_range[1]
        assert not cfg.bulk_modulus_range[0] <= e["bulk_modulus"] <= cfg.bulk_modulus_range[1]


def test_load_pulse_opposes_the_motion_for_half_a_second() -> None:
    sc = S.build_suites({"heldout": 1, "load": 60})["load"]
    cfg = TaskConfig()
    for e, (on, _) in zip(sc.episodes, sc.load_windows or [], strict=True):
        assert cfg.pump_speed_range[0] <= e["pump_speed"] <= cfg.pump_speed_range[1]
        assert cfg.bulk_modulus_range[0] <= e["bulk_modulus"] <= cfg.bulk_modulus_range[1]
        assert 30.0 <= abs(e["reference"]) <= 70.0 and e["initial_state"] == [0.0] * 5
        load = e["load_torque"]
        assert 1.5 <= on <= 2.5 and load.t_on == on and load.width == 0.5
        # positive torque brakes positive speed (Fig 9's +5 N m makes the speed dip)
        assert load(on) == math.copysign(5.0, e["reference"]) and load(on - 1e-6) == 0.0 and load(on + 0.5) == 0.0
    signs = {math.copysign(1.0, e["reference"]) for e in sc.episodes}
    assert signs == {-1.0, 1.0}


def test_load_metrics_through_the_env() -> None:
    sc = S.build_suites({"heldout": 1, "load": 2})["load"]
    gains = load_tuned_gains(GAINS_PATH.with_name("tuned_gains_robust.json"))
    series = run_suite(CascadePID.for_env(TaskConfig(), gains), sc)
    for i, s in enumerate(series):
        on = (sc.load_windows or [])[i][0]
        applied = s["load_torque"][:-1] != 0.0
        t_applied = s["time"][:-1][applied]
        # the env holds the pulse over the 100 control steps starting in [on, on + 0.5)
        assert int(applied.sum()) == 100
        assert t_applied.min() == pytest.approx(math.ceil(on / 0.005 - 1e-9) * 0.005, abs=1e-9)
        m = score(s, sc, i)
        assert m["max_dip"] > 0.0 and m["recovered"] in (0.0, 1.0) and m["limit_cycle"] in (0.0, 1.0)
        assert m["recovered"] == (0.0 if math.isnan(m["recovery_time_s"]) else 1.0)
        assert m["rms_action_change"] >= 0.0 and m["voltage_total_variation"] > 0.0 and m["peak_current"] <= 3.0 + 1e-9


def test_last_fifth_improvement_by_hand():
    from report.run import FLAT_FRACTION, last_fifth_improvement

    t = [100, 200, 300, 400, 500]  # 80 % of 500 = 400: reference ITAE at 400, the last fifth is 500
    assert last_fifth_improvement(t, [5.0, 2.0, 1.0, 1.0, 0.9]) == pytest.approx(0.1)
    assert last_fifth_improvement(t, [5.0, 2.0, 1.0, 1.0, 1.2]) == pytest.approx(-0.2)  # got worse: flat
    t2 = [100, 200, 300, 400, 450, 500]  # the minimum over 450 and 500 counts
    assert last_fifth_improvement(t2, [5, 2, 1, 1.0, 0.97, 1.1]) == pytest.approx(0.03)
    assert 0.03 < FLAT_FRACTION < 0.1
    assert last_fifth_improvement([100], [1.0]) is None
    assert last_fifth_improvement(t, [1.0, 1.0, 1.0, float("nan"), 1.0]) is None
    assert last_fifth_improvement(t, [1.0, 1.0]) is None  # no ITAE record per evaluation


def test_learning_curves_read_itae_from_evaluations_npz(tmp_path):
    from report.registry import Entry
    from report.run import learning_curves

    run = tmp_path / "ppo_seed0"
    run.mkdir()
    (run / "model.zip").write_bytes(b"")
    np.savez(
        run / "evaluations.npz",
        timesteps=np.array([10, 20, 30, 40, 50]),
        results=np.ones((5, 3)),
        ep_lengths=np.ones((5, 3)),
        itae=np.array([3.0, 2.0, 1.5, 1.0, 0.98]),
    )
    e = Entry("ppo", "rl", lambda cfg, seed: None, "x", seeds=(0,), paths=(str(run / "model.zip"),))
    c = learning_curves([e])["ppo"][0]
    assert c["itae"] == [3.0, 2.0, 1.5, 1.0, 0.98]
    assert c["last_fifth_improvement"] == pytest.approx(0.02) and c["flat"] is True


def test_design_plants_are_not_the_report_plants():
    from report.design_eval import DESIGN_LOAD_SEED, DESIGN_SEED, design_scores
    from report.registry import load_controller

    design = S.build_suites({"heldout": 3, "load": 2}, heldout_seed=DESIGN_SEED, load_seed=DESIGN_LOAD_SEED)
    report = S.build_suites({"heldout": 3, "load": 2})
    for name in ("heldout", "load"):
        assert not set(design[name].seeds) & set(report[name].seeds)
        plants = {(e["pump_speed"], e["bulk_modulus"]) for e in design[name].episodes}
        assert not plants & {(e["pump_speed"], e["bulk_modulus"]) for e in report[name].episodes}
    m = design_scores(load_controller("tuned_pid_fc"), 2, 1)
    assert {
        "nominal.itae",
        "heldout.itae",
        "heldout.worst_overshoot_pct",
        "load.recovered",
    } <= set(m)
    assert all(np.isfinite(v) for v in m.values())


def test_real_drive_suite_is_load_under_every_condition_told():
    """``real_drive``: the load suite's plants, pulses and seeds under REAL_DRIVE's conditions, which the controller
    is built for (the env's), with recovery and limit-cycle metrics."""
    from hydro_gym.envs.config import REAL_DRIVE

    sc = S.build_suites({"heldout": 0, "load": 6, "real_drive": 6})
    real, load = sc["real_drive"], sc["load"]
    assert real.seeds == load.seeds and real.episodes == load.episodes and real.load_windows == load.load_windows
    assert real.env_kwargs["conditions"] == REAL_DRIVE and "conditions" not in load.env_kwargs
    assert real.told is None and real.controller_config.conditions == REAL_DRIVE
    assert real.pulse_metrics and real.config.episode_seconds == load.config.episode_seconds


def test_design_real_drive_suites_are_not_the_report_plants():
    """``--real``: noisy, delayed and drift on design plants, disjoint from the report's, with their metrics."""
    from report.design_eval import DESIGN_LOAD_SEED, DESIGN_SEED, REAL_SUITES, design_scores
    from report.registry import load_controller

    sizes = {"heldout": 0, "load": 0, "noisy": 3, "delayed": 3, "drift": 2}
    design = S.build_suites(sizes, heldout_seed=DESIGN_SEED, load_seed=DESIGN_LOAD_SEED)
    report = S.build_suites(sizes)
    for name in REAL_SUITES:
        assert design[name].env_kwargs == report[name].env_kwargs
        plants = {(e["pump_speed"], e["bulk_modulus"]) for e in design[name].episodes}
        assert not plants & {(e["pump_speed"], e["bulk_modulus"]) for e in report[name].episodes}
    m = design_scores(load_controller("tuned_pid_fc"), 1, 0, n_real=2)
    for name in REAL_SUITES:
        assert {f"{name}.itae", f"{name}.rms_error_settled", f"{name}.limit_cycle"} <= set(m)
    assert "load.itae" not in m and all(np.isfinite(v) for v in m.values())
    with pytest.raises(ValueError, match="n_real"):
        design_scores(load_controller("tuned_pid_fc"), 1, 0, n_real=-1)


def test_design_moving_suites_are_not_the_report_plants():
    """``--moving``: tracking, sine and out_of_box on design seeds, disjoint from the report's, with their metrics."""
    from report.design_eval import (
        DESIGN_OUT_OF_BOX_SEED,
        DESIGN_SINE_SEED,
        DESIGN_TRACKING_SEED,
        MOVING_SUITES,
        design_scores,
    )
    from report.registry import load_controller

    sizes = {"heldout": 0, "load": 0, "tracking": 2, "out_of_box": 2, "sine": 2}
    seeds = {"tracking_seed": DESIGN_TRACKING_SEED, "out_of_box_seed": DESIGN_OUT_OF_BOX_SEED}
    design = S.build_suites(sizes, sine_seed=DESIGN_SINE_SEED, **seeds)
    report = S.build_suites(sizes)
    for name in MOVING_SUITES:
        assert design[name].env_kwargs == report[name].env_kwargs
        assert not set(design[name].seeds) & set(report[name].seeds)
        plants = {(e["pump_speed"], e["bulk_modulus"]) for e in design[name].episodes}
        assert not plants & {(e["pump_speed"], e["bulk_modulus"]) for e in report[name].episodes}
    m = design_scores(load_controller("tuned_pid_fc"), 1, 0, n_moving=1)
    assert {"tracking.itae", "sine.itae", "sine.rms_error_settled", "out_of_box.itae"} <= set(m)
    assert all(np.isfinite(v) for v in m.values())
    # ... and scored on the design plants, not the report's
    one = S.build_suites({**sizes, "tracking": 0, "out_of_box": 0, "sine": 1}, sine_seed=DESIGN_SINE_SEED)["sine"]
    series = run_suite(load_controller("tuned_pid_fc"), one)
    assert m["sine.itae"] == score(series[0], one, 0)["itae"]


def test_itae_windows_add_up_to_the_reported_itae_and_see_offsets_and_dither():
    """design_eval --windows: the windows' sum is the design ITAE to within the integration rule (1 %); a
    controller holding a constant voltage shows no dither, one alternating +-1 V shows 2 V a step."""
    from report.design_eval import WINDOWS, design_scores, itae_windows
    from report.registry import load_controller

    w = itae_windows(load_controller("lqi_adaptive"), 3)
    total = sum(w[f"{a:g}-{b:g}"] for a, b in zip(WINDOWS[:-1], WINDOWS[1:], strict=True))
    assert total == pytest.approx(design_scores(load_controller("lqi_adaptive"), 3, 0)["heldout.itae"], rel=0.01)

    class Alternate:
        batched = True

        def __init__(self, amp):
            self.amp, self.k = amp, 0

        def reset(self, mask=None):
            pass

        def predict(self, obs, state=None, episode_start=None, deterministic=True):
            self.k += 1
            a = self.amp * (1 if self.k % 2 else -1) / 24.0
            return np.full((np.atleast_2d(obs).shape[0], 1), a, np.float32), state

    assert itae_windows(Alternate(0.0), 2)["end_dv"] == 0.0
    assert itae_windows(Alternate(1.0), 2)["end_dv"] == pytest.approx(2.0, rel=0.02)  # one logged pair repeats
    assert itae_windows(Alternate(0.0), 2)["end_offset"] > 1.0  # 0 V: the motor never reaches its set value


def test_the_readme_leaderboard_is_the_shipped_reports_numbers(tmp_path):
    """README.md's leaderboard block is ``python -m report.readme_tables`` of reports/benchmark.json; the command
    rewrites a stale block and --check catches one."""
    from pathlib import Path

    from report.readme_tables import main

    root = Path(__file__).resolve().parents[1]
    assert main(["--check"]) == 0, (
        "README.md is out of date with reports/benchmark.json (python -m report.readme_tables)"
    )
    stale = tmp_path / "README.md"
    stale.write_text((root / "README.md").read_text().replace("| `mpc_oracle` | mpc |", "| `mpc_oracle` | pid |"))
    assert main(["--readme", str(stale), "--check"]) == 1
    assert main(["--readme", str(stale)]) == 0 and stale.read_text() == (root / "README.md").read_text()
