"""rl-zoo3 with agents/rl_zoo3.yml (slow, needs the ``zoo`` extra), and the env id in fresh processes.

The id tests always run: ``gymnasium.make("hydro_gym:HydroSpeed-v0")`` must work in a process that never
imported hydro_gym (Gymnasium imports the module before the ``:``), which is what SubprocVecEnv workers are.
"""

from __future__ import annotations

import json
import math
import os
import subprocess
import sys
import textwrap
from pathlib import Path

import numpy as np
import pytest

ROOT = Path(__file__).resolve().parents[1]
FIXTURE = ROOT / "tests" / "fixtures" / "ppo_residual_v0"  # the v0 residual PPO on the tuned PID (seed 0)
CONF = ROOT / "agents" / "rl_zoo3.yml"


def _env() -> dict[str, str]:
    # Fresh interpreters must find hydro_gym through the installed package, not through the repo on sys.path.
    env = {k: v for k, v in os.environ.items() if k != "PYTHONPATH"}
    env["OMP_NUM_THREADS"] = "1"
    return env


# --------------------------------------------------------------------------- the id (issue 12, item 6)
def test_prefixed_id_needs_no_import_in_a_fresh_process(tmp_path):
    code = textwrap.dedent(
        """
        import sys
        import gymnasium
        assert "hydro_gym" not in sys.modules
        env = gymnasium.make("hydro_gym:HydroSpeed-v0")
        obs, _ = env.reset(seed=0)
        obs, r, term, trunc, _ = env.step(env.action_space.sample())
        print(obs.shape, "hydro_gym" in sys.modules)
        """
    )
    out = subprocess.run([sys.executable, "-c", code], cwd=tmp_path, env=_env(), capture_output=True, text=True)
    assert out.returncode == 0, out.stderr
    assert out.stdout.split() == ["(9,)", "True"]  # the prefix imported hydro_gym, which registered the id


def test_bare_id_needs_the_import(tmp_path):
    code = "import gymnasium\ngymnasium.make('HydroSpeed-v0')\n"
    out = subprocess.run([sys.executable, "-c", code], cwd=tmp_path, env=_env(), capture_output=True, text=True)
    assert out.returncode != 0 and "NameNotFound" in out.stderr  # documented: the bare id needs `import hydro_gym`


def test_subproc_vec_env_workers_with_the_prefixed_id(tmp_path):
    """A script that never imports hydro_gym: SB3's SubprocVecEnv workers (forkserver) build the env themselves."""
    script = tmp_path / "vec.py"
    script.write_text(
        textwrap.dedent(
            """
            import sys
            import numpy as np
            from stable_baselines3.common.env_util import make_vec_env
            from stable_baselines3.common.vec_env import SubprocVecEnv

            if __name__ == "__main__":
                venv = make_vec_env("hydro_gym:HydroSpeed-v0", n_envs=2, seed=0, vec_env_cls=SubprocVecEnv)
                obs = venv.reset()
                for _ in range(5):
                    obs, reward, done, info = venv.step(np.zeros((2, 1), dtype=np.float32))
                venv.close()
                print(obs.shape, reward.shape, "hydro_gym" in sys.modules)
            """
        )
    )
    out = subprocess.run([sys.executable, str(script)], cwd=tmp_path, env=_env(), capture_output=True, text=True)
    assert out.returncode == 0, out.stderr
    assert out.stdout.split() == ["(2,", "9)", "(2,)", "False"]  # the main process never imported hydro_gym


def test_subproc_vec_env_in_process():
    from stable_baselines3.common.env_util import make_vec_env
    from stable_baselines3.common.vec_env import SubprocVecEnv

    venv = make_vec_env("hydro_gym:HydroSpeed-v0", n_envs=2, seed=0, vec_env_cls=SubprocVecEnv)
    try:
        obs = venv.reset()
        assert obs.shape == (2, 9)
        obs, reward, done, _ = venv.step(np.zeros((2, 1), dtype=np.float32))
        assert obs.shape == (2, 9) and reward.shape == (2,) and np.all(np.isfinite(reward))
    finally:
        venv.close()


# --------------------------------------------------------------------------- agents/rl_zoo3.yml (no rl-zoo3 needed)
def test_zoo_file_matches_agents_config():
    """Each entry reproduces the v0 agents' config (agents/config.py V0_CONFIGS): a change there must be made here."""
    yaml = pytest.importorskip("yaml")  # PyYAML comes with the zoo (and sweep) extra, not with the base install
    from agents.config import V0_CONFIGS

    docs = {p.stem: yaml.safe_load(p.read_text()) for p in _conf_files()}
    ppo = docs["rl_zoo3"]["HydroSpeed-v0"]
    cfg = V0_CONFIGS["ppo"]
    assert not cfg.features and cfg.final_std == 0.0  # the zoo file has neither
    for key in ("n_steps", "batch_size", "n_epochs", "gamma", "gae_lambda", "clip_range", "ent_coef", "vf_coef"):
        assert ppo[key] == getattr(cfg, key), key
    assert ppo["max_grad_norm"] == cfg.max_grad_norm and ppo["n_envs"] == cfg.n_envs
    kind, lr0 = ppo["learning_rate"].split("_")  # rl-zoo3's lin_<initial>: linear decay to 0, as anneal_lr
    assert kind == "lin" and float(lr0) == cfg.learning_rate and cfg.anneal_lr
    assert ppo["normalize"] is True and cfg.normalize_obs and cfg.normalize_reward  # VecNormalize obs and reward
    assert ppo["env_kwargs"] == dict(cfg.env_kwargs)
    assert ppo["policy_kwargs"] == (
        f"dict(log_std_init={cfg.log_std_init:g}, net_arch=dict(pi={list(cfg.net_arch)}, vf={list(cfg.net_arch)}))"
    )
    assert ppo["env_wrapper"] == [
        {"agents.shaping.TimeWeightedError": {"weight": cfg.itae_weight, "episode_seconds": 2.0}}
    ]
    sac, scfg = docs["rl_zoo3_sac"]["HydroSpeed-v0"], V0_CONFIGS["sac"]
    for key in ("buffer_size", "learning_starts", "batch_size", "tau", "gamma", "train_freq"):
        assert sac[key] == getattr(scfg, key), key
    assert sac["learning_rate"] == scfg.learning_rate and not scfg.anneal_lr  # constant
    assert sac["gradient_steps"] == scfg.gradient_steps and sac["ent_coef"] == scfg.ent_coef
    assert sac["n_envs"] == scfg.n_envs and "normalize" not in sac  # SAC reads the raw observation
    assert sac["policy_kwargs"] == f"dict(net_arch={list(scfg.net_arch)})"
    assert sac["env_kwargs"] == dict(scfg.env_kwargs)
    res = docs["rl_zoo3_ppo_residual"]["HydroSpeed-v0"]
    assert {k: v for k, v in res.items() if k != "env_wrapper"} == {k: v for k, v in ppo.items() if k != "env_wrapper"}
    (wrap,) = res["env_wrapper"][0].items()
    assert wrap[0] == "agents.residual.ResidualActionWrapper"
    assert wrap[1]["base"] == "tuned_pid_robust" and wrap[1]["scale"] == 0.3
    assert res["env_wrapper"][1] == ppo["env_wrapper"][0]


def test_zoo_v1_entries_match_the_current_config():
    """The HydroSpeed-v1 entries are agents/config.py's PPOConfig / SACConfig defaults: wrappers and callback too."""
    yaml = pytest.importorskip("yaml")
    from agents.config import V1_CONFIGS, PPOConfig, SACConfig
    from agents.features import FeatureSpec
    from train import DEFAULT_TIMESTEPS

    docs = {p.stem: yaml.safe_load(p.read_text()) for p in _conf_files()}
    budgets = {"HydroSpeed-v1": 6_000_000, "HydroSpeedReal-v0": DEFAULT_TIMESTEPS["ppo"]}  # v1: its day's default
    for env_id, cfg in (("HydroSpeed-v1", V1_CONFIGS["ppo"]), ("HydroSpeedReal-v0", PPOConfig())):
        ppo = docs["rl_zoo3"][env_id]
        assert cfg.env_id == env_id
        for key in ("n_steps", "batch_size", "n_epochs", "gamma", "gae_lambda", "clip_range", "ent_coef", "vf_coef"):
            assert ppo[key] == getattr(cfg, key), key
        assert ppo["n_envs"] == cfg.n_envs and ppo["n_timesteps"] == budgets[env_id]
        assert ppo["learning_rate"] == "lin_3e-4" and cfg.learning_rate == 3e-4 and cfg.anneal_lr
        assert ppo["normalize"] is True and cfg.normalize_obs and cfg.normalize_reward
        assert json.loads(json.dumps(ppo.get("env_kwargs", {}))) == json.loads(json.dumps(dict(cfg.env_kwargs)))
        assert ppo["policy_kwargs"] == (
            f"dict(log_std_init={cfg.log_std_init:g}, net_arch=dict(pi={list(cfg.net_arch)}, vf={list(cfg.net_arch)}))"
        )
        spec = FeatureSpec(
            dt=0.005, history=cfg.feature_history, error_scale=cfg.feature_error_scale,
            leak_scale=cfg.feature_leak_scale, speed_diff_scale=cfg.feature_speed_diff_scale,
            reference_rate_scale=cfg.feature_reference_rate_scale,
        )  # fmt: skip
        wrappers = [
            {"agents.shaping.TimeWeightedError": {"weight": cfg.itae_weight, "episode_seconds": 2.0}},
            {"agents.features.PrecisionFeatures": {"spec": spec.to_dict()}},
        ]
        assert cfg.features and ppo["env_wrapper"] == wrappers, env_id
        ((name, kw),) = ppo["callback"][0].items()
        assert name == "agents.schedules.StdSchedule"
        assert kw == {
            "std0": pytest.approx(math.exp(cfg.log_std_init)),
            "std1": cfg.final_std,
            "total": budgets[env_id],
        }
    wrappers[1] = {"agents.features.PrecisionFeatures": {"spec": FeatureSpec().to_dict()}}
    sac, scfg = docs["rl_zoo3_sac"]["HydroSpeed-v1"], V1_CONFIGS["sac"]
    assert isinstance(scfg, SACConfig) and scfg.env_id == "HydroSpeed-v1" and not scfg.env_kwargs
    for key in ("buffer_size", "learning_starts", "batch_size", "tau", "gamma", "train_freq"):
        assert sac[key] == getattr(scfg, key), key
    assert sac["learning_rate"] == "lin_3e-4" and scfg.learning_rate == 3e-4 and scfg.anneal_lr
    assert sac["gradient_steps"] == scfg.gradient_steps and sac["n_envs"] == scfg.n_envs
    assert sac["n_timesteps"] == DEFAULT_TIMESTEPS["sac"] and "normalize" not in sac and not scfg.normalize_obs
    assert scfg.features and sac["env_wrapper"] == [
        {"agents.shaping.TimeWeightedError": {"weight": scfg.itae_weight, "episode_seconds": 2.0}},
        wrappers[1],
    ]


@pytest.mark.slow
def test_rl_zoo3_v1_run_loads_with_its_precision_features(tmp_path):
    """A tiny zoo PPO run on HydroSpeed-v1 with the v1 entry; report.load_controller puts the features back."""
    pytest.importorskip("rl_zoo3")
    logs = tmp_path / "logs"
    run = _zoo_train(logs, "HydroSpeed-v1", CONF, 512, "--hyperparams", "n_envs:4", "batch_size:64")
    assert (run / "HydroSpeed-v1.zip").is_file() and (run / "HydroSpeed-v1" / "vecnormalize.pkl").is_file()
    from agents.features import FeatureController
    from agents.policy import find_agent
    from report import load_controller

    files = find_agent(run)
    assert files.features is not None and files.stats == run / "HydroSpeed-v1" / "vecnormalize.pkl"
    with pytest.raises(ValueError, match=r"vecnormalize\.pkl is a pickle.*trusted=True"):
        load_controller(run)  # rl-zoo3's statistics are a pickle: loaded only when trusted
    ctrl = load_controller(run, trusted=True)
    assert isinstance(ctrl, FeatureController) and ctrl.vecnormalize is not None
    from hydro_gym.controllers import rollout
    from hydro_gym.envs import HydroSpeedVectorEnv

    series = rollout(HydroSpeedVectorEnv(num_envs=2), ctrl, seed=[0, 1])
    assert all(np.isfinite(s["motor_speed"]).all() for s in series)


def _conf_files() -> list[Path]:
    return sorted((ROOT / "agents").glob("rl_zoo3*.yml"))


def test_zoo_residual_gains_are_the_pretrained_agents():
    """The residual entry pins the base gains the v0 residual agents were trained with (tests/fixtures)."""
    import json

    yaml = pytest.importorskip("yaml")
    res = yaml.safe_load((ROOT / "agents" / "rl_zoo3_ppo_residual.yml").read_text())["HydroSpeed-v0"]
    gains = res["env_wrapper"][0]["agents.residual.ResidualActionWrapper"]["gains"]
    run = json.loads((ROOT / "tests" / "fixtures" / "ppo_residual_v0" / "run.json").read_text())
    assert gains == pytest.approx(run["residual"]["gains"], rel=1e-12)


# --------------------------------------------------------------------------- rl-zoo3 end to end (slow)
def _zoo(*argv: str, cwd: Path) -> subprocess.CompletedProcess:
    env = _env()
    env["PYTHONPATH"] = str(ROOT)  # the wrappers named in the yml (agents.shaping, agents.residual) live in the repo
    return subprocess.run([sys.executable, "-m", *argv], cwd=cwd, env=env, capture_output=True, text=True, timeout=900)


def _zoo_train(logs: Path, env_id: str, conf: Path, steps: int, *extra: str) -> Path:
    """A tiny rl-zoo3 PPO run (seed 0, no evaluation) into ``logs``; its run folder."""
    train = _zoo(
        "rl_zoo3.train", "--algo", "ppo", "--env", env_id, "--gym-packages", "hydro_gym",
        "--conf-file", str(conf), "-n", str(steps), "-f", str(logs), "--seed", "0", "--eval-freq", "-1",
        "--log-interval", "-1", *extra,
        cwd=ROOT,
    )  # fmt: skip
    assert train.returncode == 0, train.stdout[-3000:] + train.stderr[-3000:]
    (run,) = (logs / "ppo").glob(f"{env_id}_*")
    return run


@pytest.mark.slow
def test_rl_zoo3_train_enjoy_and_score(tmp_path):
    pytest.importorskip("rl_zoo3")
    logs = tmp_path / "logs"
    run = _zoo_train(logs, "HydroSpeed-v0", CONF, 4096)
    assert (run / "HydroSpeed-v0.zip").is_file()
    stats = run / "HydroSpeed-v0" / "vecnormalize.pkl"
    assert stats.is_file()  # normalize: from the yml, saved where rl-zoo3 keeps it
    config = (run / "HydroSpeed-v0" / "config.yml").read_text()
    assert "agents.shaping.TimeWeightedError" in config and "w_overshoot" in config  # the yml was used

    enjoy = _zoo(
        "rl_zoo3.enjoy", "--algo", "ppo", "--env", "HydroSpeed-v0", "--gym-packages", "hydro_gym",
        "-f", str(logs), "--no-render", "-n", "400", "--deterministic",
        cwd=ROOT,
    )  # fmt: skip
    assert enjoy.returncode == 0, enjoy.stdout[-3000:] + enjoy.stderr[-3000:]

    ctrl = _load_zoo_controller(run)
    from hydro_gym.controllers import rollout
    from hydro_gym.envs import make
    from hydro_gym.metrics import episode_metrics

    env = make("HydroSpeed-v0", domain_randomization=False)
    options = {"reference": 60.0, "load_torque": 0.0, "initial_state": [0.0] * 5}
    series = rollout(env, ctrl, seed=0, options=options)
    m = episode_metrics(series)
    assert series["time"].size == 401  # 2 s at 5 ms: the env's own truncation, no TimeLimit needed
    assert np.isfinite(m["itae"]) and m["itae"] > 0.0
    itae, over = m["itae"], m["overshoot_pct"]
    print(f"zoo PPO after 4096 steps, nominal step to 60 rad/s: ITAE {itae:.3g} rad s, OS {over:.3g} %")


def _load_zoo_controller(run: Path):
    """The zoo run as a controller.

    LEAD, ON MERGE: when report.load_controller exists (the report branch), the first branch below is
    taken and this test checks it reads ``<run>/HydroSpeed-v0/vecnormalize.pkl``. Until then the fallback
    loads the zoo model and its statistics through SB3 and the project's SB3Controller adapter.
    """
    try:
        from report import load_controller  # type: ignore[attr-defined]
    except ImportError:
        load_controller = None
    if load_controller is not None:
        return load_controller(str(run), trusted=True)  # our own run: its statistics are a pickle
    # ---- fallback: SB3 directly (no report.load_controller in this branch) ----
    import pickle

    from stable_baselines3 import PPO

    from agents.policy import SB3Controller

    model = PPO.load(run / "HydroSpeed-v0.zip", device="cpu")
    with (run / "HydroSpeed-v0" / "vecnormalize.pkl").open("rb") as fh:
        vn = pickle.load(fh)
    vn.training, vn.norm_reward = False, False
    return SB3Controller(model, vn, name="zoo_ppo")


# --------------------------------------------------------------------------- a residual zoo run keeps its PID base
RESIDUAL_CONF = ROOT / "agents" / "rl_zoo3_ppo_residual.yml"
OBS = np.zeros((3, 9), dtype=np.float32)
OBS[:, 0] = [0.5, -0.5, 0.05]  # speed errors (scaled)
OBS[:, 1] = [0.5, -0.5, 0.2]  # references (scaled)


def _residual_wrapper_kwargs() -> dict:
    yaml = pytest.importorskip("yaml")
    res = yaml.safe_load(RESIDUAL_CONF.read_text())["HydroSpeed-v0"]
    return res["env_wrapper"][0]["agents.residual.ResidualActionWrapper"]


def _expected_residual_action(model_zip: Path, stats: Path, kwargs: dict) -> tuple[np.ndarray, np.ndarray]:
    """clip(a_base + scale a_policy, -1, 1) built without agents.policy: the yml's base, SB3's own loader."""
    import pickle

    from stable_baselines3 import PPO

    from agents.residual import make_base

    model = PPO.load(model_zip, device="cpu")
    with stats.open("rb") as fh:
        vn = pickle.load(fh)
    a_pol, _ = model.predict(vn.normalize_obs(OBS), deterministic=True)
    base = make_base(
        kwargs["base"],
        kwargs["gains"],
        speed_deadband=kwargs.get("speed_deadband"),
        reference_jump_rate=kwargs.get("reference_jump_rate"),
    )
    a_base, _ = base.predict(OBS, deterministic=True)
    expected = np.clip(np.asarray(a_base, np.float32) + np.float32(kwargs["scale"]) * a_pol, -1.0, 1.0)
    return expected, np.asarray(a_pol)


def _zoo_config_text(wrappers: str) -> str:
    """A config.yml in the layout rl-zoo3 dumps (an OrderedDict as a list of [key, value] pairs)."""
    return (
        "!!python/object/apply:collections.OrderedDict\n"
        "- - - batch_size\n    - 256\n"
        "  - - env_kwargs\n    - w_overshoot: 3.0\n"
        f"  - - env_wrapper\n{wrappers}"
        "  - - n_envs\n    - 4\n"
        "  - - normalize\n    - true\n"
        "  - - policy\n    - MlpPolicy\n"
    )


def _residual_wrappers_text(kwargs: dict) -> str:
    gains = "".join(f"            {k}: {v!r}\n" for k, v in sorted(kwargs["gains"].items()))
    return (
        "    - - agents.residual.ResidualActionWrapper:\n"
        f"          base: {kwargs['base']}\n"
        "          gains:\n"
        f"{gains}"
        f"          scale: {kwargs['scale']}\n"
        f"          speed_deadband: {kwargs['speed_deadband']}\n"
        f"          reference_jump_rate: {kwargs['reference_jump_rate']}\n"
        "      - agents.shaping.TimeWeightedError:\n"
        "          episode_seconds: 2.0\n"
        "          weight: 10.0\n"
    )


def _fake_zoo_run(tmp_path: Path, config: str) -> Path:
    """An rl-zoo3 run folder around the v0 residual PPO's network and statistics (no training)."""
    import shutil

    run = tmp_path / "logs" / "ppo" / "HydroSpeed-v0_1"
    (run / "HydroSpeed-v0").mkdir(parents=True)
    shutil.copy(FIXTURE / "model.zip", run / "HydroSpeed-v0.zip")
    shutil.copy(FIXTURE / "model.vecnormalize.pkl", run / "HydroSpeed-v0" / "vecnormalize.pkl")
    (run / "HydroSpeed-v0" / "config.yml").write_text(config)
    return run


def test_zoo_residual_config_puts_the_base_back(tmp_path):
    """A hand-written zoo config.yml naming ResidualActionWrapper: the run loads as the shipped residual agent."""
    from agents.policy import find_agent
    from agents.residual import ResidualController
    from report import load_controller
    from report.registry import ReportError, agent_entry

    kwargs = _residual_wrapper_kwargs()
    run = _fake_zoo_run(tmp_path, _zoo_config_text(_residual_wrappers_text(kwargs)))
    files = find_agent(run)
    assert files.run_file is None and files.zoo_config == run / "HydroSpeed-v0" / "config.yml"
    assert files.label == "ppo_residual"
    # the wrapper's defaults: the base's own friction compensation (0), no task (a PID needs none)
    assert files.residual == {
        **kwargs,
        "friction_compensation": None,
        "task": None,
    }
    assert kwargs["speed_deadband"] == 0.0 and kwargs["reference_jump_rate"] == 0.0  # pinned with the gains
    ctrl = load_controller(str(run), trusted=True)  # the fake run's statistics are a pickle
    assert isinstance(ctrl, ResidualController) and ctrl.name == "ppo_residual" and ctrl.scale == 0.3
    expected, a_pol = _expected_residual_action(
        run / "HydroSpeed-v0.zip", run / "HydroSpeed-v0" / "vecnormalize.pkl", kwargs
    )
    assert np.abs(a_pol).max() > 1e-3  # the policy's part is not negligible, so a missing base would show
    np.testing.assert_array_equal(ctrl.predict(OBS)[0], expected)  # a fresh base, as the expected one
    # same network, statistics and base gains as the shipped agent: the same actions (both bases fresh)
    ctrl.reset()
    shipped = load_controller(FIXTURE)
    shipped.reset()
    np.testing.assert_array_equal(ctrl.predict(OBS)[0], shipped.predict(OBS)[0])
    with pytest.raises(ReportError, match="is a ppo_residual agent.*given as ppo"):
        agent_entry([str(run)], name="ppo", algo="ppo")
    assert agent_entry([str(run)], name="ppo_residual", algo="ppo").name == "ppo_residual"


def test_zoo_config_without_residual_wrapper_is_a_plain_policy(tmp_path):
    from agents.policy import SB3Controller, find_agent, load_agent

    pytest.importorskip("yaml")
    plain = "    - - agents.shaping.TimeWeightedError:\n          episode_seconds: 2.0\n          weight: 10.0\n"
    run = _fake_zoo_run(tmp_path, _zoo_config_text(plain))
    assert find_agent(run).residual is None and find_agent(run).label == "ppo"
    assert isinstance(load_agent(run, trusted=True), SB3Controller)


def test_zoo_residual_config_forms_and_refusals(tmp_path, monkeypatch):
    from agents.policy import find_agent

    pytest.importorskip("yaml")
    # the bare-name form: the wrapper's defaults (tuned_pid, 0.3, the base's current gains)
    run = _fake_zoo_run(tmp_path / "a", _zoo_config_text("    - agents.residual.ResidualActionWrapper\n"))
    assert find_agent(run).residual == {
        "base": "tuned_pid", "scale": 0.3, "gains": None, "friction_compensation": None, "speed_deadband": None,
        "reference_jump_rate": None, "task": None,
    }  # fmt: skip
    # the VecEnv form, rl-zoo3's vec_env_wrapper (applied inside VecNormalize)
    vec = _zoo_config_text("    - []\n").replace(
        "  - - n_envs",
        "  - - vec_env_wrapper\n    - agents.residual.VecResidualAction:\n        scale: 0.2\n  - - n_envs",
    )
    run = _fake_zoo_run(tmp_path / "b", vec)
    assert find_agent(run).residual["scale"] == 0.2
    bad = _zoo_config_text("    - - agents.residual.ResidualActionWrapper:\n          scael: 0.3\n")
    run = _fake_zoo_run(tmp_path / "c", bad)
    with pytest.raises(
        ValueError, match=r"config\.yml: agents\.residual\.ResidualActionWrapper takes no argument.*scael"
    ):
        find_agent(run)
    # without PyYAML a residual zoo run is refused, not loaded without its base
    run = _fake_zoo_run(tmp_path / "d", _zoo_config_text("    - agents.residual.ResidualActionWrapper\n"))
    monkeypatch.setitem(sys.modules, "yaml", None)
    with pytest.raises(ValueError, match=r"config\.yml names an agents\.residual wrapper: reading it needs PyYAML"):
        find_agent(run)


@pytest.mark.slow
def test_rl_zoo3_residual_run_loads_with_its_base(tmp_path):
    """A zoo run of agents/rl_zoo3_ppo_residual.yml is scored as base + scale * policy, not as the bare policy."""
    pytest.importorskip("rl_zoo3")
    from agents.residual import ResidualController
    from report import load_controller

    logs = tmp_path / "logs"
    run = _zoo_train(logs, "HydroSpeed-v0", RESIDUAL_CONF, 2048)
    assert "agents.residual.ResidualActionWrapper" in (run / "HydroSpeed-v0" / "config.yml").read_text()
    kwargs = _residual_wrapper_kwargs()
    ctrl = load_controller(str(run), trusted=True)
    assert isinstance(ctrl, ResidualController), type(ctrl)
    assert ctrl.name == "ppo_residual" and ctrl.scale == kwargs["scale"]
    assert ctrl.files.residual["gains"] == kwargs["gains"] and ctrl.files.residual["base"] == kwargs["base"]
    expected, a_pol = _expected_residual_action(
        run / "HydroSpeed-v0.zip", run / "HydroSpeed-v0" / "vecnormalize.pkl", kwargs
    )
    assert np.abs(a_pol).max() > 1e-4  # the policy's part is not zero, so the test tells base+policy from base
    ctrl.reset()
    np.testing.assert_array_equal(ctrl.predict(OBS)[0], expected)
