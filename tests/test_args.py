"""train.py's arguments: every --hp and --env-kwargs value range-checked, unknown env ids, --algo None, and a
budget SB3 rounds up said on stderr. Each error is one line, exit 2, and writes nothing."""

from __future__ import annotations

import contextlib
import dataclasses
import json
import subprocess
import sys
from pathlib import Path

import pytest

import train
from agents.config import _ALGO_RANGES, RANGES, PPOConfig, SACConfig, config_for, from_dict

ROOT = Path(__file__).resolve().parents[1]
TINY_PPO = ["--hp", "n_steps=64", "--hp", "batch_size=64", "--hp", "n_epochs=1", "--n-envs", "2", "--vec", "dummy"]
QUIET = ["--no-report", "--no-progress"]


def _refused(tmp_path: Path, capsys: pytest.CaptureFixture[str], *argv: str) -> str:
    out = tmp_path / "run"
    with pytest.raises(SystemExit) if "None" in " ".join(argv) else contextlib.nullcontext():
        rc = train.main(["--out", str(out), "--timesteps", "1", "--eval-freq", "0", *argv, *QUIET])
        assert rc == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and err.startswith("train.py: error: "), err
    assert not out.exists() and not list(tmp_path.iterdir()), "an argument error writes nothing"
    return err


# --------------------------------------------------------------------------- the reproductions
@pytest.mark.parametrize(
    ("argv", "needle"),
    [
        (["--hp", "learning_rate=-1"], "--hp learning_rate must be > 0, got -1.0"),  # was a traceback
        (["--hp", "batch_size=0"], "--hp batch_size must be an integer >= 2"),  # was a traceback
        (["--hp", "n_epochs=0"], "--hp n_epochs must be an integer >= 1, got 0"),  # was a traceback
        (["--hp", "gamma=2"], "--hp gamma must be in (0, 1], got 2.0"),  # trained silently
        (["--hp", "clip_range=-1"], "--hp clip_range must be > 0, got -1.0"),  # trained silently
        (["--hp", "net_arch=[0]"], "--hp net_arch must be a list of integers >= 1, got [0]"),  # trained silently
        (["--hp", "learning_rate=NaN"], "--hp learning_rate must be > 0, got nan"),
        (["--algo", "sac", "--hp", "tau=0"], "--hp tau must be in (0, 1], got 0.0"),
        (["--algo", "sac", "--hp", "ent_coef=auto_-1"], "--hp ent_coef must be \"auto\""),
        (["--algo", "sac", "--hp", "target_entropy=low"], "--hp target_entropy must be \"auto\" or a finite number"),
        (["--algo", "sac", "--hp", "target_entropy=inf"], "--hp target_entropy must be \"auto\" or a finite number"),
        (["--algo", "sac", "--hp", "sde_sample_freq=0"], "--hp sde_sample_freq must be an integer >= 1, or -1"),
        (["--env-id", "HydroSpeed-v9"], "--env-id 'HydroSpeed-v9' is not a registered Gymnasium id; the HydroSpeed "
         "ids: HydroSpeed-v0, HydroSpeed-v1"),  # was a 39-line traceback
        (["--env-id", "hydro_gym:HydroSpeed-v9"], "the HydroSpeed ids: HydroSpeed-v0, HydroSpeed-v1"),
        (["--env-id", "no_such_module:Thing-v0"], "is not a registered Gymnasium id"),
        (["--env-kwargs", '{"dt": -1}'], "--env-kwargs: dt must be positive, got -1"),
        (["--env-kwargs", '{"load_prob": 2}'], "--env-kwargs: load_prob must lie in [0, 1], got 2"),
        (["--env-kwargs", '{"reference_range": [80, 20]}'], "--env-kwargs: reference_range must satisfy"),
        (["--algo", "None"], "--algo None: None is not a value; leave --algo out for its default"),  # was accepted
        (["--seed=None"], "--seed None: None is not a value"),
    ],
)  # fmt: skip
def test_bad_values_are_one_line_errors_naming_the_field_and_range(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], argv: list[str], needle: str
) -> None:
    hp = [] if "--algo" in argv else TINY_PPO[:6]  # the tiny PPO's own --hp, overridden by a later one
    err = _refused(tmp_path, capsys, *hp, *argv)
    assert needle in err, err


def test_algo_none_from_the_command_line(tmp_path: Path) -> None:
    r = subprocess.run([sys.executable, str(ROOT / "train.py"), "--out", str(tmp_path / "r"), "--algo", "None"],
                       capture_output=True, text=True, cwd=tmp_path, timeout=120)  # fmt: skip
    assert r.returncode == 2 and r.stderr.strip().splitlines() == [
        "train.py: error: --algo None: None is not a value; leave --algo out for its default"
    ]


# --------------------------------------------------------------------------- every field has a range
@pytest.mark.parametrize("cls", [PPOConfig, SACConfig])
def test_every_numeric_field_has_a_range_and_its_default_is_in_it(cls: type) -> None:
    rules = {**RANGES, **_ALGO_RANGES[cls.__name__]}
    for f in dataclasses.fields(cls):
        default = getattr(cls(), f.name)
        if isinstance(default, bool) or f.name == "env_kwargs":  # switches; the env checks its own keywords
            continue
        assert f.name in rules, f"{cls.__name__}.{f.name} has no range in agents.config.RANGES"
        assert rules[f.name][0](default), (f.name, default)


BAD = {
    "learning_rate": 0.0, "n_steps": 0, "batch_size": 1, "n_epochs": 0, "gamma": 0.0, "gae_lambda": 1.5,
    "clip_range": 0.0, "ent_coef": -0.1, "vf_coef": -1.0, "max_grad_norm": 0.0, "log_std_init": float("inf"),
    "final_std": -0.1, "net_arch": (64, -1), "feature_history": -1, "feature_settle_band": -1.0, "n_envs": 0,

    "feature_error_scale": 0.0, "feature_leak_scale": -1.0, "feature_speed_diff_scale": 0.0,
    "itae_weight": -1.0, "buffer_size": 0, "learning_starts": -1, "tau": 1.5, "train_freq": 0, "gradient_steps": 0,
    "target_entropy": "nan", "sde_sample_freq": -2,
}  # fmt: skip


@pytest.mark.parametrize("algo", ["ppo", "sac"])
def test_each_field_out_of_range_is_refused_by_the_config(algo: str) -> None:
    names = {f.name for f in dataclasses.fields(config_for(algo))}
    for name, value in BAD.items():
        if name not in names or (algo == "sac" and name in ("ent_coef", "batch_size")):
            continue
        with pytest.raises(ValueError, match=f"^{name} must be "):
            config_for(algo, **{name: value})
    if algo == "sac":
        with pytest.raises(ValueError, match="^batch_size must be an integer >= 1"):
            config_for("sac", batch_size=0)
        for ok in ("auto", "auto_0.1", "0.05"):
            config_for("sac", ent_coef=ok)


def test_sac_text_fields_take_numbers_from_the_command_line() -> None:
    """Reproduction: ``--hp ent_coef=0.01`` was refused ("expected a str like 'auto'"): JSON read it as a number.

    SAC's ``ent_coef`` and ``target_entropy`` are text that SB3 also reads as numbers; ``--hp`` keeps them as typed.
    """
    from agents.plan import parse_hp

    hp = parse_hp("sac", ["ent_coef=0.01", "target_entropy=-4", "use_sde=true", "sde_sample_freq=8"])
    assert hp == {"ent_coef": "0.01", "target_entropy": "-4", "use_sde": True, "sde_sample_freq": 8}
    kw = config_for("sac", **hp).sb3_kwargs()
    assert kw["target_entropy"] == -4.0 and kw["ent_coef"] == "0.01" and kw["use_sde"] and kw["sde_sample_freq"] == 8
    assert config_for("sac", target_entropy="auto").sb3_kwargs()["target_entropy"] == "auto"


def test_the_shipped_records_are_in_range() -> None:
    for path in sorted((ROOT / "agents" / "pretrained").glob("*/run.json")):
        run = json.loads(path.read_text())
        if isinstance(run.get("config"), dict):
            from_dict(run["algo"], run["config"])  # raises on a field out of range


# --------------------------------------------------------------------------- the budget
def test_a_budget_below_one_rollout_is_rounded_up_and_said(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    """Reproduction: a budget below one rollout silently became a whole rollout (16 384 steps by default)."""
    out = tmp_path / "run"
    assert train.main(["--out", str(out), "--timesteps", "100", "--eval-freq", "0", *TINY_PPO, *QUIET]) == 0
    err = capsys.readouterr().err
    assert "train.py: note: ppo takes 128 env steps at a time (2 envs): --timesteps 100 ends at 128" in err, err
    assert json.loads((out / "run.json").read_text())["num_timesteps"] == 128
    # a budget of whole rollouts says nothing
    assert train.main(["--out", str(tmp_path / "b"), "--timesteps", "256", "--eval-freq", "0", *TINY_PPO, *QUIET]) == 0
    assert "note:" not in capsys.readouterr().err


# --------------------------------------------------------------------------- SAC's feature fields
SAC_FEATURES = {"feature_history": 8, "feature_history_actions": False, "feature_settle_band": 0.5,
                "feature_error_scale": 3.0, "feature_leak_scale": 0.1, "feature_speed_diff_scale": 3.0}  # fmt: skip


def test_sac_feature_fields_are_set_by_hp_and_reach_the_agent_record(tmp_path: Path) -> None:
    """``--algo sac --hp feature_*``: SAC's precision features take PPO's fields (history, zoom), so a SAC for the
    real drive can train at the noisy sensor's zoom; the agent's record carries them for evaluation."""
    from agents import plan as plan_lib
    from agents.features import FeatureSpec

    hp = [a for k, v in SAC_FEATURES.items() for a in ("--hp", f"{k}={str(v).lower()}")]
    p = train.plan(train.parse_args(["--algo", "sac", "--out", str(tmp_path / "r"), *hp]))
    cfg = plan_lib.run_config(p, None)
    assert isinstance(cfg, SACConfig) and {k: getattr(cfg, k) for k in SAC_FEATURES} == SAC_FEATURES
    spec = FeatureSpec.from_dict(dict(plan_lib.agent_spec(p, cfg, None).features or {}))
    assert (spec.history, spec.history_actions, spec.settle_band) == (8, False, 0.5)
    assert (spec.error_scale, spec.leak_scale, spec.speed_diff_scale) == (3.0, 0.1, 3.0)
    for name, bad in (("feature_history", "-1"), ("feature_error_scale", "0"), ("feature_leak_scale", "-1")):
        with pytest.raises(train.UsageError, match=f"^--hp {name} must be "):
            train.plan(train.parse_args(["--algo", "sac", "--out", str(tmp_path / name), "--hp", f"{name}={bad}"]))


def test_a_sac_record_before_the_feature_fields_resumes_at_the_ideal_zoom() -> None:
    """A run.json written before SAC had feature fields (the v1 sac agents) resumes with no history at the ideal
    sensors' zoom, not at today's real-drive defaults; the v1 recipe is :data:`V1_CONFIGS` ``["sac"]``."""
    from agents.config import V1_CONFIGS, as_dict

    old = as_dict(V1_CONFIGS["sac"])
    for key in SAC_FEATURES:
        del old[key]
    cfg = from_dict("sac", old)
    assert cfg == V1_CONFIGS["sac"] and SACConfig().feature_history == 8 and SACConfig().feature_error_scale == 3.0
    assert from_dict("sac", as_dict(SACConfig())) == SACConfig()  # a newer record: its own values


def test_the_shipped_records_rebuild_their_agents_features() -> None:
    """Every shipped run.json's config, read back by ``from_dict``, makes the precision features its agent.json
    holds: a resumed or retrained shipped run sees what the shipped agent sees."""
    from agents import plan as plan_lib
    from agents.features import FeatureSpec

    seen = set()
    for path in sorted((ROOT / "agents" / "pretrained").glob("*/run.json")):
        run, agent = json.loads(path.read_text()), json.loads((path.parent / "agent.json").read_text())
        if not isinstance(run.get("config"), dict) or agent.get("features") is None:
            continue
        cfg = from_dict(run["algo"], run["config"], run["env_id"])
        rebuilt = plan_lib._features(cfg, agent["env_id"], dict(agent["task"]))
        assert FeatureSpec.from_dict(rebuilt) == FeatureSpec.from_dict(agent["features"]), path
        seen.add(run["algo"])
    assert seen == {"ppo", "sac"}


def test_the_defaults_train_on_the_shipped_sets_distributions() -> None:
    """``python train.py`` and ``python train.py --algo sac --residual hold --residual-scale 0.1`` train on the env
    keywords the shipped ``ppo`` and ``sac`` seeds trained on (a record's config holds the defaults of its day, and
    ``--env-kwargs`` on top of them: the two merged are what it trained on), and PPO's default features are the
    shipped seeds', so that the two recipes' defaults cannot drift from what ships."""
    import json
    from pathlib import Path

    from agents.config import REAL_DRIVE_TRAINING, SAC_REAL_DRIVE_TRAINING, config_for

    def plain(kw: object) -> object:
        return json.loads(json.dumps(dict(kw) if isinstance(kw, tuple) else kw))

    assert config_for("ppo").env_kwargs == REAL_DRIVE_TRAINING
    assert config_for("sac").env_kwargs == SAC_REAL_DRIVE_TRAINING
    pretrained = Path(__file__).resolve().parents[1] / "agents" / "pretrained"
    for seed in (0, 1, 2):
        ppo = json.loads((pretrained / f"ppo_seed{seed}" / "run.json").read_text())
        trained = {**ppo["config"]["env_kwargs"], **json.loads(ppo["settings"]["env_kwargs"])}
        assert trained == plain(REAL_DRIVE_TRAINING), seed
        features = {k: v for k, v in ppo["config"].items() if k.startswith("feature")}
        assert features == {k: plain(getattr(config_for("ppo"), k)) for k in features}, seed
        sac = json.loads((pretrained / f"sac_seed{seed}" / "run.json").read_text())
        assert json.loads(sac["settings"]["env_kwargs"]) == plain(SAC_REAL_DRIVE_TRAINING), seed
