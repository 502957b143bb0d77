"""agents.spec: the agent record written once at training, the only input to the envs and to loading."""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import numpy as np
import pytest

import train
from agents.convert import write_record
from agents.policy import find_agent, load_agent
from agents.spec import SPEC_NAME, AgentSpec, write_spec

ROOT = Path(__file__).resolve().parents[1]
TINY_PPO = ["--hp", "n_steps=64", "--hp", "batch_size=64", "--hp", "n_epochs=1", "--n-envs", "2", "--vec", "dummy"]
QUIET = ["--no-report", "--no-progress", "--eval-freq", "0"]
#: The shipped folders and the v0 residual fixture: one of each kind (PPO, SAC, residual with features, v0).
OLD_FOLDERS = [
    ROOT / "agents" / "pretrained" / "ppo_seed0",
    ROOT / "agents" / "pretrained" / "sac_seed0",
    ROOT / "agents" / "pretrained" / "ppo_residual_trim_seed0",
    ROOT / "tests" / "fixtures" / "ppo_residual_v0",
]


def _actions(ctrl, steps: int = 5) -> np.ndarray:
    rng = np.random.default_rng(1)
    out = []
    for _ in range(steps):
        out.append(ctrl.predict(rng.normal(0.0, 0.3, size=(32, 9)).astype(np.float32))[0])
    return np.stack(out)


@pytest.fixture(scope="module")
def residual_run(tmp_path_factory: pytest.TempPathFactory) -> Path:
    out = tmp_path_factory.mktemp("spec") / "run"
    argv = ["--out", str(out), "--timesteps", "128", "--residual", "tuned_pid_robust", "--residual-scale", "0.2"]
    assert train.main([*argv, *TINY_PPO, *QUIET]) == 0
    return out


def test_training_writes_the_spec_and_the_loader_reads_it(residual_run: Path) -> None:
    spec = AgentSpec.read(residual_run / SPEC_NAME)
    run = json.loads((residual_run / "run.json").read_text())
    assert (spec.algo, spec.env_id, spec.label) == ("ppo", "HydroSpeedReal-v0", "ppo_residual")
    assert spec.residual is not None and spec.residual["base"] == "tuned_pid_robust" and spec.residual["scale"] == 0.2
    assert spec.features is not None and spec.features == run["features"]
    assert spec.normalize_obs == run["config"]["normalize_obs"]
    assert AgentSpec.from_run(run, "ppo") == spec  # run.json repeats the record's fields for older readers
    files = find_agent(residual_run)
    assert files.spec_file == residual_run / SPEC_NAME and files.agent == spec


def test_the_spec_is_what_loading_builds(residual_run: Path, tmp_path: Path) -> None:
    """The loader builds the controller from agent.json, not from run.json: change the record, the agent changes."""
    copy = tmp_path / "run"
    shutil.copytree(residual_run, copy)
    before = _actions(load_agent(copy))
    data = json.loads((copy / SPEC_NAME).read_text())
    data["residual"]["scale"] = 0.5
    (copy / SPEC_NAME).write_text(json.dumps(data))
    ctrl = load_agent(copy)
    assert ctrl.scale == 0.5 and not np.array_equal(_actions(ctrl), before)
    data["algo"] = "sac"
    (copy / SPEC_NAME).write_text(json.dumps(data))
    with pytest.raises(ValueError, match="agent.json says 'sac'"):
        find_agent(copy)


def test_the_spec_is_written_once(residual_run: Path, tmp_path: Path) -> None:
    spec = AgentSpec.read(residual_run / SPEC_NAME)
    assert write_spec(residual_run, spec) == residual_run / SPEC_NAME  # the same record: nothing to do
    other = AgentSpec(**{**{k: getattr(spec, k) for k in spec.__dataclass_fields__}, "normalize_obs": False})
    with pytest.raises(ValueError, match="already holds another agent spec"):
        write_spec(residual_run, other)


def test_a_bad_record_is_refused_naming_the_file(tmp_path: Path) -> None:
    f = tmp_path / SPEC_NAME
    good = AgentSpec("ppo", "HydroSpeed-v1").to_dict()
    assert AgentSpec.from_dict(good) == AgentSpec("ppo", "HydroSpeed-v1")
    for bad, needle in (
        ({**good, "format": "other/1"}, "not an agent spec of format"),
        ({**good, "colour": "red"}, r"unknown field\(s\) \['colour'\]"),
        ({**good, "algo": "dqn"}, "algo must be 'ppo' or 'sac'"),
        ({**good, "residual": {"base": "tuned_pid", "scale": 0.3, "mode": "gate"}}, "residual mode 'gate'"),
    ):
        f.write_text(json.dumps(bad))
        with pytest.raises(ValueError, match=needle) as exc:
            AgentSpec.read(f)
        assert str(f) in str(exc.value)


@pytest.mark.parametrize("folder", OLD_FOLDERS, ids=lambda p: p.name)
def test_old_folders_convert_with_bit_identical_actions(folder: Path, tmp_path: Path) -> None:
    """A folder without agent.json (as the shipped ones were) loads from its run.json's fields; the record written
    from them by ``python -m agents.convert --spec`` loads with the same actions, bit for bit, and is the record
    the shipped folder carries."""
    copy = tmp_path / folder.name
    shutil.copytree(folder, copy)
    (copy / SPEC_NAME).unlink(missing_ok=True)  # the folder as it was before it carried its record
    original = load_agent(copy)
    path = write_record(copy)
    if (folder / SPEC_NAME).exists():
        assert path.read_text() == (folder / SPEC_NAME).read_text()
    assert path == copy / SPEC_NAME
    converted = load_agent(copy)
    assert converted.files.spec_file == path and converted.files.agent == original.files.agent
    np.testing.assert_array_equal(_actions(converted), _actions(original))
    with pytest.raises(ValueError, match="exists already"):
        write_record(copy)


def _zoo_run(tmp_path: Path, spec: dict) -> Path:
    """An rl-zoo3 run folder (its layout, no training) around the v0 residual fixture's network, whose config.yml
    names agents.spec.zoo_wrapper with ``spec``."""
    yaml = pytest.importorskip("yaml")
    fixture = ROOT / "tests" / "fixtures" / "ppo_residual_v0"
    run = tmp_path / "logs" / "ppo" / "HydroSpeed-v0_1"
    (run / "HydroSpeed-v0").mkdir(parents=True)
    shutil.copy(fixture / "model.zip", run / "HydroSpeed-v0.zip")
    shutil.copy(fixture / "model.vecnormalize.json", run / "HydroSpeed-v0.vecnormalize.json")
    config = {
        "env_wrapper": [{"agents.spec.zoo_wrapper": {"spec": spec}}],
        "normalize": True,
        "policy": "MlpPolicy",
        "policy_kwargs": "dict(log_std_init=-0.5, net_arch=dict(pi=[64, 64], vf=[64, 64]))",
    }
    (run / "HydroSpeed-v0" / "config.yml").write_text(yaml.safe_dump(config))
    return run


def test_the_zoo_wrapper_is_the_spec(tmp_path: Path) -> None:
    """rl-zoo3's form of the spec: its env is the spec's env, and the loader reads the spec back from config.yml,
    so a zoo run acts as the train.py run with the same record, bit for bit."""
    import gymnasium

    from agents.spec import zoo_wrapper

    fixture = ROOT / "tests" / "fixtures" / "ppo_residual_v0"
    old = find_agent(fixture).agent
    fields = {"algo": "ppo", "env_id": "HydroSpeed-v0", "task": dict(old.task), "residual": dict(old.residual or {}),
              "itae_weight": 10.0}  # fmt: skip
    run = _zoo_run(tmp_path, fields)
    files = find_agent(run)
    assert files.run_file is None and files.agent == AgentSpec(**fields, normalize_obs=True)
    np.testing.assert_array_equal(_actions(load_agent(run)), _actions(load_agent(fixture)))

    spec = files.agent
    zoo_env = zoo_wrapper(gymnasium.make("HydroSpeed-v0", **spec.task), fields)
    own_env = spec.env_fn(shaping=True)()
    (a, _), (b, _) = zoo_env.reset(seed=3), own_env.reset(seed=3)
    for k in range(20):
        np.testing.assert_array_equal(a, b)
        act = np.array([0.3 * np.sin(k)], dtype=np.float32)
        a, ra, *_ = zoo_env.step(act)
        b, rb, *_ = own_env.step(act)
        assert ra == rb

    (run / "HydroSpeed-v0" / "config.yml").write_text(
        (run / "HydroSpeed-v0" / "config.yml").read_text().replace("algo: ppo", "algo: sac")
    )
    with pytest.raises(ValueError, match="says 'sac'"):
        find_agent(run)
