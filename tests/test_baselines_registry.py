"""baselines.registry: the one registry of named baselines, used by the report's rows and the residual bases."""

from __future__ import annotations

import numpy as np
import pytest

from baselines import registry
from hydro_gym.envs.config import TaskConfig

SLOW_TASK = {"dt": 0.01, "max_voltage": 12.0}


def test_report_rows_are_the_registry_baselines():
    """The report builds its baseline rows from the registry (the same factories, roles as data)."""
    from report.registry import REGISTRY, SHOWN

    for name in SHOWN:
        assert REGISTRY[name].make is registry.BASELINES[name].make
        assert REGISTRY[name].family == registry.BASELINES[name].family
    assert [n for n, e in REGISTRY.items() if e.ceiling] == ["mpc_oracle"]
    assert registry.BASELINES["mpc_oracle"].role == "ceiling"


def test_residual_bases_are_the_registry_ones_marked_so():
    from agents.residual import base_gains, base_names

    assert base_names() == ["default_pid", "hold", "lqi_adaptive", "tuned_pid", "tuned_pid_fc", "tuned_pid_robust"]
    # and "hold", the previous action (an incremental action), which is no baseline
    assert base_names() == sorted(["hold", *(n for n, b in registry.BASELINES.items() if b.residual_base)])
    assert "hold" not in registry.BASELINES and base_gains("hold") is None
    assert "mpc_oracle" not in base_names()
    assert base_gains("tuned_pid_robust") == registry.BASELINES["tuned_pid_robust"].gains()
    assert base_gains("lqi_adaptive") is None


@pytest.mark.parametrize("name", ["paper_pid", "tuned_pid", "tuned_pid_robust", "tuned_pid_fc", "default_pid",
                                  "mpc_adaptive", "mpc_oracle", "mpc_nominal"])  # fmt: skip
def test_every_baseline_is_built_for_the_task(name):
    """Built for dt=0.01 s and 12 V, a baseline acts at that period and voltage limit (not the 5 ms / 24 V default)."""
    c = registry.make(name, TaskConfig.from_kwargs(SLOW_TASK), 0)
    assert (c.dt, c.max_voltage) == (0.01, 12.0)


def test_a_residual_base_is_built_for_the_env_it_wraps():
    """The wrapper's base runs at its env's period and voltage (a PID base used to run at 5 ms and 24 V)."""
    from agents.residual import ResidualActionWrapper, make_base
    from hydro_gym.envs import HydroSpeedEnv

    for base in ("tuned_pid", "tuned_pid_fc", "default_pid"):
        env = ResidualActionWrapper(HydroSpeedEnv(**SLOW_TASK), base=base, scale=0.3)
        assert (env.base.dt, env.base.max_voltage) == (0.01, 12.0)
        built = make_base(base, task=SLOW_TASK)
        assert (built.dt, built.max_voltage) == (0.01, 12.0)


def test_recorded_gains_win_over_the_file():
    """A residual agent's recorded gains rebuild its base, whatever the gains file says now."""
    from agents.residual import make_base

    gains = {**registry.BASELINES["tuned_pid_robust"].gains(), "speed_kp": 1e-3}  # type: ignore[dict-item]
    base = make_base("tuned_pid_robust", gains=gains)
    assert base.gains.speed_kp == 1e-3
    assert make_base("tuned_pid_robust").gains.speed_kp != 1e-3


def test_registry_cascade_equals_the_tuner_construction():
    """The registry's cascades act bit for bit as the ones the tuner's loaders build."""
    from baselines import tune

    cfg = TaskConfig()
    obs = np.tile(np.linspace(-0.5, 0.5, 9, dtype=np.float32), (4, 1))
    obs[:, 0] = np.array([0.1, -0.3, 0.7, 0.0], dtype=np.float32)
    for name, ref in (("tuned_pid_robust", tune.tuned_pid_robust(cfg)), ("tuned_pid_fc", tune.tuned_pid_fc(cfg))):
        mine = registry.make(name, cfg)
        for _ in range(5):
            a, _ = mine.predict(obs)
            b, _ = ref.predict(obs)
            np.testing.assert_array_equal(a, b)


def test_unknown_names_are_refused_naming_the_known_ones():
    with pytest.raises(ValueError, match="unknown baseline 'pidd'.*tuned_pid"):
        registry.get("pidd")
    with pytest.raises(ValueError, match="role must be"):
        registry.Baseline("x", "pid", registry.BASELINES["tuned_pid"].make, "", role="best")


def test_cached_rows_keep_their_controller_module():
    """The report keys a cached row on its factory's module: an MPC row's stays baselines/mpc.py (a wrapper in the
    registry would key every MPC row on the registry and every baseline it imports, and throw the cache away)."""
    import inspect
    from pathlib import Path

    from report.registry import REGISTRY

    cached = [e for e in REGISTRY.values() if e.cached]
    assert {e.name for e in cached} == {"mpc_adaptive", "mpc_oracle", "mpc_nominal"}
    for e in cached:
        assert Path(inspect.getsourcefile(e.make) or "").name == "mpc.py", e.name


def test_the_registry_builds_the_cascades_with_their_estimator_as_the_tuner_does():
    """On the real drive's sensors a registry cascade filters as ``baselines.tune``'s factory does (actions equal)."""
    import numpy as np

    from baselines import tune
    from baselines.registry import BASELINES
    from hydro_gym.benchmark.scoring import run_suite
    from hydro_gym.benchmark.suites import build_suites

    suite = build_suites({"noisy": 2, "heldout": 2})["noisy"]
    cfg = suite.controller_config
    for name, reference in (("tuned_pid_robust", tune.tuned_pid_robust), ("tuned_pid_fc", tune.tuned_pid_fc)):
        ctrl = BASELINES[name].make(cfg, 0)
        assert ctrl.estimator is not None and ctrl.estimator.filtering
        got, want = run_suite(ctrl, suite), run_suite(reference(cfg, 0), suite)
        for g, w in zip(got, want, strict=True):
            np.testing.assert_array_equal(g["action"], w["action"])
