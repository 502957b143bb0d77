"""Loading controllers and agents: every shipped name, run folders, refusals."""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import numpy as np
import pytest

from agents.policy import find_agent, load_agent
from report import load_controller
from report.__main__ import main
from report.registry import PRETRAINED, REGISTRY, ReportError, agent_entry, manifest_entries, read_manifest

SHIPPED = (
    "paper_pid",
    "tuned_pid_robust",
    "tuned_pid_fc",
    "lqi_adaptive",
    "ppo",
    "sac",
    "ppo_residual_trim",
)
OBS = np.zeros((3, 9), dtype=np.float32)
OBS[:, 0] = [0.5, -0.5, 0.0]  # speed errors (scaled)
OBS[:, 1] = [0.5, -0.5, 0.2]  # references (scaled)


def _copy_run(name: str, dest: Path) -> Path:
    out = dest / name
    shutil.copytree(PRETRAINED / name, out)
    return out


@pytest.mark.parametrize("name", SHIPPED)
def test_every_shipped_name_loads_a_protocol_controller(name: str) -> None:
    ctrl = load_controller(name)
    ctrl.reset(None)
    ctrl.reset(np.array([True, False, True]))
    a, _ = ctrl.predict(OBS, state=None, episode_start=np.ones(3, bool), deterministic=True)
    a = np.asarray(a)
    assert a.shape == (3, 1) and np.all(np.isfinite(a)) and np.all(np.abs(a) <= 1.0)
    # feedback: a positive speed error asks for more voltage than a negative one
    assert a[0, 0] > a[1, 0], name


def test_agent_paths_folder_and_zip_load_the_same_policy() -> None:
    a = load_controller(PRETRAINED / "ppo_seed1")
    b = load_controller(PRETRAINED / "ppo_seed1" / "model.zip")
    assert a.name == b.name == "ppo" and a.files.stats == b.files.stats is not None
    np.testing.assert_array_equal(a.predict(OBS)[0], b.predict(OBS)[0])
    assert load_controller(PRETRAINED / "ppo_residual_trim_seed0").name == "ppo_residual"  # labelled from run.json
    with pytest.raises(ValueError, match="unknown controller 'nope'"):
        load_controller("nope")


def test_missing_normalisation_stats_are_refused_naming_the_file(tmp_path: Path) -> None:
    run = _copy_run("ppo_seed0", tmp_path)
    (run / "model.vecnormalize.pkl").unlink()
    (run / "model.vecnormalize.json").unlink(missing_ok=True)  # the statistics of the safe format too
    with pytest.raises(ValueError, match=r"normalize_obs.*model\.vecnormalize\.pkl is missing"):
        load_agent(run)
    # best_model.zip needs its own stats file too
    shutil.copy(run / "model.zip", run / "best_model.zip")
    with pytest.raises(ValueError, match=r"best_model\.vecnormalize\.pkl is missing"):
        load_agent(run / "best_model.zip")
    # a run without normalisation (SAC) needs none
    sac = _copy_run("sac_seed0", tmp_path)
    ctrl = load_agent(sac)  # the shipped SAC's incremental action: the policy inside the hold composition
    assert find_agent(sac).stats is None and getattr(ctrl, "policy", ctrl).vecnormalize is None


def _plain_ppo(folder: Path) -> Path:
    """An untrained PPO on HydroSpeed-v0's bare observation, saved with VecNormalize statistics (train.py's layout)."""
    from stable_baselines3 import PPO
    from stable_baselines3.common.env_util import make_vec_env
    from stable_baselines3.common.vec_env import VecNormalize

    import hydro_gym  # noqa: F401  (registers the ids)

    venv = VecNormalize(make_vec_env("HydroSpeed-v0", n_envs=1, seed=0))
    venv.reset()
    venv.step(np.zeros((1, 1), dtype=np.float32))  # statistics that are not the identity
    from agents.factory import save_agent

    model = PPO("MlpPolicy", venv, n_steps=16, batch_size=16, seed=0, device="cpu")
    folder.mkdir(parents=True)
    save_agent(model, folder / "model.zip")  # SB3's files and the safe ones (weights, statistics, record)
    return folder


def test_rl_zoo3_run_folder_finds_its_stats(tmp_path: Path) -> None:
    plain = _plain_ppo(tmp_path / "plain")
    run = tmp_path / "logs" / "ppo" / "HydroSpeed-v0_1"
    (run / "HydroSpeed-v0").mkdir(parents=True)
    shutil.copy(plain / "model.zip", run / "HydroSpeed-v0.zip")
    (run / "HydroSpeed-v0" / "config.yml").write_text(
        "!!python/object/apply:collections.OrderedDict\n- - - normalize\n    - true\n"
    )
    with pytest.raises(ValueError, match=r"rl-zoo3 run normalised.*HydroSpeed-v0/vecnormalize\.pkl is missing"):
        load_agent(run)
    shutil.copy(plain / "model.vecnormalize.pkl", run / "HydroSpeed-v0" / "vecnormalize.pkl")
    with pytest.raises(ValueError, match=r"vecnormalize\.pkl is a pickle.*trusted=True"):
        load_agent(run)  # rl-zoo3's statistics are a pickle: loaded only when trusted
    ctrl = load_agent(run, trusted=True)
    assert ctrl.files.stats == run / "HydroSpeed-v0" / "vecnormalize.pkl"
    ref = load_agent(plain)
    np.testing.assert_array_equal(ctrl.predict(OBS)[0], ref.predict(OBS)[0])  # same stats, same actions


def test_algorithm_is_read_from_the_file_and_a_mismatch_refused(tmp_path: Path) -> None:
    sac = PRETRAINED / "sac_seed0"
    with pytest.raises(ValueError, match="is a SAC model, not PPO"):
        load_agent(sac, algo="ppo")
    with pytest.raises(ReportError, match="is a SAC model, given as ppo"):
        agent_entry([str(sac)], name="ppo", algo="ppo")
    with pytest.raises(ReportError, match="is a ppo_residual agent.*given as ppo"):
        agent_entry([str(PRETRAINED / "ppo_residual_trim_seed0")], name="ppo", algo="ppo")
    run = _copy_run("sac_seed1", tmp_path)
    info = json.loads((run / "run.json").read_text())
    (run / "run.json").write_text(json.dumps({**info, "algo": "ppo"}))
    with pytest.raises(ValueError, match="is a SAC model but its .*run.json says 'ppo'"):
        find_agent(run)
    with pytest.raises(ValueError, match="holds no agent"):
        find_agent(tmp_path)


def _fake_pretrained(tmp_path: Path, seeds_present: tuple[int, ...], listed: tuple[int, ...] = (0, 1)) -> Path:
    root = tmp_path / "pretrained"
    root.mkdir(parents=True)
    for s in seeds_present:
        shutil.copytree(PRETRAINED / f"sac_seed{s}", root / f"sac_seed{s}")
    manifest = {"agents": {"sac": {"seeds": list(listed), "folder": "sac_seed{seed}", "kind": "sac_residual"}}}
    (root / "manifest.json").write_text(json.dumps(manifest))
    return root


def test_a_partial_seed_set_is_refused_unless_allowed(tmp_path: Path) -> None:
    root = _fake_pretrained(tmp_path, (0,))
    with pytest.raises(
        ReportError, match=r"lists seeds \[0, 1\] but .*sac_seed1/model.zip is missing.*--allow-partial"
    ):
        manifest_entries(pretrained=root)
    entries, info = manifest_entries(allow_partial=True, pretrained=root)
    assert entries[0].seeds == (0,) and info["sac"] == {"seeds": [0], "manifest_seeds": [0, 1], "missing": [1]}
    full = _fake_pretrained(tmp_path / "b", (0, 1))
    entries, info = manifest_entries(pretrained=full)
    assert entries[0].seeds == (0, 1) and info["sac"]["missing"] == []


def test_the_shipped_manifest_lists_what_is_shipped() -> None:
    manifest = read_manifest()
    assert set(manifest) == {"ppo", "sac", "ppo_residual_trim"}
    entries, info = manifest_entries()  # refuses if any listed seed were missing
    assert all(len(e.seeds) == 3 for e in entries)
    # folder names equal the leaderboard's names, and nothing unlisted is shipped
    assert all(spec["folder"] == name + "_seed{seed}" for name, spec in manifest.items())
    listed = {spec["folder"].format(seed=s) for spec in manifest.values() for s in spec["seeds"]}
    assert {p.name for p in PRETRAINED.iterdir() if p.is_dir()} == listed


def test_cli_errors_are_one_line_and_exit_2(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    out = tmp_path / "out"
    assert main(["--pretrained", str(tmp_path / "nothing"), "--out", str(out)]) == 2
    err = capsys.readouterr().err.strip()
    assert "\n" not in err and err.startswith("report: error:") and "manifest.json not found" in err
    assert not (out / "benchmark.json").exists()  # no empty verdict written
    root = _fake_pretrained(tmp_path, (0,))
    assert main(["--pretrained", str(root), "--out", str(out), "--controllers", "sac"]) == 2
    err = capsys.readouterr().err.strip()
    assert "\n" not in err and "--allow-partial" in err
    assert main(["--ppo", str(PRETRAINED / "sac_seed0"), "--out", str(out)]) == 2
    assert "is a SAC model, given as ppo" in capsys.readouterr().err
    assert main(["--controllers", "tuned_pidd", "--out", str(out)]) == 2
    assert "unknown controller(s) ['tuned_pidd']" in capsys.readouterr().err


def test_registry_entries_are_well_formed() -> None:
    for name, e in REGISTRY.items():
        assert e.name == name and e.family in ("pid", "mpc", "rl", "hybrid")
    assert {n for n, e in REGISTRY.items() if e.family == "pid"} == {
        "paper_pid",
        "tuned_pid_robust",
        "tuned_pid_fc",
        "lqi_adaptive",
    }
    assert {n for n, e in REGISTRY.items() if e.family == "mpc"} == {"mpc_adaptive", "mpc_oracle", "mpc_nominal"}


def test_report_sac_option_takes_the_shipped_incremental_sac() -> None:
    """``python -m report --sac RUN`` takes a ``sac_residual`` run (the shipped SAC's kind) as the ``sac`` row, and
    still refuses a kind the option does not list."""
    from report.__main__ import AGENT_OPTIONS

    sac = PRETRAINED / "sac_seed0"
    algo, kinds = AGENT_OPTIONS["sac"]
    entry = agent_entry([str(sac)], name="sac", algo=algo, kinds=kinds)
    assert entry.name == "sac" and entry.family == "rl"
    with pytest.raises(ReportError, match="is a sac_residual agent.*given as sac"):
        agent_entry([str(sac)], name="sac", algo="sac")
