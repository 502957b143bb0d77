"""train.py: output folders, checkpoints, exact resume, argument errors, loading files (tiny budgets)."""

from __future__ import annotations

import ast
import dataclasses
import inspect
import json
import os
import pickle
import random
import shutil
import signal
import subprocess
import sys
import time
import zipfile
from pathlib import Path

import numpy as np
import pytest
import torch

import train
from agents import checkpoint as ck
from agents.factory import load_model, make_model, make_vec_env, save_agent, vecnormalize_path
from agents.policy import load_controller

ROOT = Path(__file__).resolve().parents[1]

# A PPO small enough to train in seconds: 2 envs x 64 steps per rollout, one epoch.
TINY_PPO = ["--hp", "n_steps=64", "--hp", "batch_size=64", "--hp", "n_epochs=1", "--n-envs", "2", "--vec", "dummy"]
QUIET = ["--no-report", "--no-progress"]


def _main(*argv: str) -> int:
    return train.main([*argv])


@pytest.fixture(scope="module")
def ppo_run(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """One tiny PPO run: 512 steps, checkpoints every 128 (4 written, 2 kept), evaluations every 128."""
    out = tmp_path_factory.mktemp("ppo") / "run"
    rc = _main("--out", str(out), "--timesteps", "512", "--checkpoint-freq", "128", "--eval-freq", "128",
               "--n-eval-episodes", "1", *TINY_PPO, *QUIET)  # fmt: skip
    assert rc == 0
    return out


def _one_line_error(capsys: pytest.CaptureFixture[str], *needles: str) -> str:
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1, err
    assert err.startswith("train.py: error: "), err
    for n in needles:
        assert n in err, (n, err)
    return err


# --------------------------------------------------------------------------- the CLI
def test_every_args_field_has_a_docstring_and_tyro_parses() -> None:
    tree = ast.parse(inspect.getsource(train.Args))
    body = tree.body[0].body  # type: ignore[attr-defined]
    documented = {
        node.target.id
        for node, nxt in zip(body, body[1:], strict=False)
        if isinstance(node, ast.AnnAssign)
        and isinstance(node.target, ast.Name)
        and isinstance(nxt, ast.Expr)
        and isinstance(nxt.value, ast.Constant)
    }
    assert documented == {f.name for f in dataclasses.fields(train.Args)}
    args = train.parse_args(
        ["--algo", "sac", "--timesteps", "7", "--no-report", "--hp", "gamma=0.9", "--hp", "tau=0.01"]
    )
    assert (args.algo, args.timesteps, args.report, args.hp) == ("sac", 7, False, ("gamma=0.9", "tau=0.01"))


def test_cli_library_errors_exit_2() -> None:
    with pytest.raises(SystemExit) as exc:
        train.parse_args(["--algo", "dqn"])
    assert exc.value.code == 2


def test_default_out_is_under_the_repository_root(monkeypatch: pytest.MonkeyPatch, tmp_path: Path) -> None:
    monkeypatch.chdir(tmp_path)  # not relative to the working directory
    p = train.plan(train.parse_args(["--algo", "sac", "--seed", "3"]))
    assert p.out.parent == ROOT / "runs"
    assert p.out.name.startswith("HydroSpeedReal-v0__sac__3__")
    assert not p.out.exists()


def test_the_feature_scales_reach_the_agent_record(tmp_path: Path) -> None:
    """--hp feature_error_scale / feature_leak_scale / feature_speed_diff_scale: the zoom of the precision
    features (a noisy sensor wants a wider one) is the agent's record, so evaluation applies the same."""
    from agents import plan as plan_lib

    argv = ["--out", str(tmp_path / "r"), "--hp", "feature_error_scale=3.0", "--hp", "feature_leak_scale=0.1",
            "--hp", "feature_history=2", "--hp", "feature_speed_diff_scale=4.0"]  # fmt: skip
    p = train.plan(train.parse_args(argv))
    spec = plan_lib.agent_spec(p, plan_lib.run_config(p, None), None)
    assert spec.features is not None
    f = dict(spec.features)
    assert (f["error_scale"], f["leak_scale"], f["speed_diff_scale"]) == (3.0, 0.1, 4.0)
    default = train.plan(train.parse_args(["--out", str(tmp_path / "d")]))
    spec = plan_lib.agent_spec(default, plan_lib.run_config(default, None), None)
    assert dict(spec.features or {})["error_scale"] == 3.0 and spec.env_id == "HydroSpeedReal-v0"
    assert dict(spec.task)["conditions"]["randomize"] is True  # the recipe's training distribution
    # on another id the recipe's env keywords are not applied: HydroSpeed-v1 stays the ideal task
    v1 = train.plan(train.parse_args(["--out", str(tmp_path / "v1"), "--env-id", "HydroSpeed-v1"]))
    assert dict(plan_lib.agent_spec(v1, plan_lib.run_config(v1, None), None).task) == {}


def test_the_default_task_holds_the_noisy_suite_inside_its_sensor_range(tmp_path: Path) -> None:
    """Issue 26: the default PPO trains on sensor levels up to 1.5x the real drive's, so the ``noisy`` suite's
    sensor (:data:`hydro_gym.envs.config.SENSORS`) is inside the training range, not at its edge, while the other
    conditions stay the real drive's; with the edge at the suite's own level the policy chattered there."""
    from agents import plan as plan_lib
    from hydro_gym.envs.config import REAL_DRIVE, SENSORS

    p = train.plan(train.parse_args(["--out", str(tmp_path / "d")]))
    task = dict(plan_lib.agent_spec(p, plan_lib.run_config(p, None), None).task)
    assert task["w_action_rate"] == 1.0  # the 0.3 before chattered on the noisy suite, 3.0 overshot (docs/HISTORY.md)
    cond = task["conditions"]
    sensor = ("speed_noise", "swash_speed_noise", "angle_noise", "pressure_noise", "current_noise", "speed_quantum")
    for name in sensor:
        assert cond[name] == pytest.approx(1.5 * getattr(SENSORS, name)) and cond[name] > getattr(SENSORS, name), name
    for name, value in dataclasses.asdict(REAL_DRIVE).items():
        if name not in sensor and name not in ("measurement_delay", "randomize"):
            assert cond[name] == value, name
    assert (cond["measurement_delay"], cond["randomize"]) == (1, True)


# --------------------------------------------------------------------------- argument errors: one line, exit 2, no file
@pytest.mark.parametrize(
    ("argv", "needle"),
    [
        (["--timesteps", "-5"], "--timesteps must be >= 1, got -5"),
        (["--timesteps", "0"], "--timesteps must be >= 1"),
        (["--n-envs", "0"], "--n-envs must be >= 1, got 0"),
        (["--n-envs", "-2"], "--n-envs must be >= 1, got -2"),
        (["--eval-freq", "-1"], "--eval-freq must be >= 0 (0: no evaluation), got -1"),
        (["--checkpoint-freq", "0"], "--checkpoint-freq must be >= 1"),
        (["--n-eval-episodes", "0"], "--n-eval-episodes must be >= 1"),
        (["--residual-scale", "-0.1"], "--residual-scale must be > 0"),
        (["--env-kwargs", '{"w_overshoot": 3,}'], "--env-kwargs is not valid JSON"),
        (["--env-kwargs", "[1, 2]"], "--env-kwargs must be a JSON object"),
        (["--env-kwargs", '{"no_such_keyword": 1}'], "no_such_keyword"),
        (["--hp", "lerning_rate=1e-3"], "valid: anneal_lr, batch_size"),
        (["--hp", "n_steps=abc"], "--hp n_steps='abc': expected a int"),
        (["--hp", "gamma"], "--hp expects KEY=VALUE"),
        (["--residual", "pid_of_my_own"], "valid: default_pid, hold, lqi_adaptive, tuned_pid, tuned"),
    ],
)
def test_argument_errors_are_one_line_exit_2_and_write_nothing(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], argv: list[str], needle: str
) -> None:
    out = tmp_path / "run"
    # a tiny budget first (the last occurrence of an option wins), so a broken guard fails fast instead of training
    assert _main("--out", str(out), "--timesteps", "1", "--eval-freq", "0", *TINY_PPO, *argv, *QUIET) == 2
    err = _one_line_error(capsys, needle)
    if argv[0] == "--env-kwargs" and "JSON" in needle:
        assert argv[1] in err  # the offending text is shown
    assert not out.exists()


def test_argument_error_from_the_command_line_has_no_traceback(tmp_path: Path) -> None:
    out = tmp_path / "run"
    r = subprocess.run(
        [sys.executable, str(ROOT / "train.py"), "--out", str(out), "--eval-freq", "-1"],
        capture_output=True, text=True, cwd=tmp_path, timeout=120,
    )  # fmt: skip
    assert r.returncode == 2
    assert r.stderr.strip() == "train.py: error: --eval-freq must be >= 0 (0: no evaluation), got -1"
    assert not out.exists()


# --------------------------------------------------------------------------- output folders
def test_new_run_refuses_a_non_empty_out(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    out = tmp_path / "run"
    out.mkdir()
    (out / "model.zip").write_bytes(b"precious")
    assert _main("--out", str(out), "--timesteps", "1", "--eval-freq", "0", *TINY_PPO, *QUIET) == 2
    _one_line_error(capsys, str(out), "--resume", "--force")
    assert (out / "model.zip").read_bytes() == b"precious" and len(list(out.iterdir())) == 1


def test_force_moves_the_old_run_aside(tmp_path: Path) -> None:
    out = tmp_path / "run"
    out.mkdir()
    (out / "model.zip").write_bytes(b"precious")
    assert _main("--out", str(out), "--force", "--timesteps", "1", "--eval-freq", "0", *TINY_PPO, *QUIET) == 0
    aside = [p for p in tmp_path.iterdir() if p.name.startswith("run.old-")]
    assert len(aside) == 1 and (aside[0] / "model.zip").read_bytes() == b"precious"
    assert json.loads((out / "run.json").read_text())["num_timesteps"] == 128  # one rollout of 2 x 64
    assert not (out / "evaluations.npz").exists()  # --eval-freq 0: no evaluation


def test_a_run_failing_before_its_first_checkpoint_leaves_no_folder(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    def broken(*a: object, **k: object) -> None:
        raise RuntimeError("boom")

    monkeypatch.setattr(train, "make_model", broken)
    out = tmp_path / "deep" / "run"
    with pytest.raises(RuntimeError, match="boom"):
        _main("--out", str(out), *TINY_PPO, *QUIET)
    assert not out.exists()
    out.mkdir(parents=True)  # an empty folder given by the user stays, empty (its parents went: the run made them)
    with pytest.raises(RuntimeError, match="boom"):
        _main("--out", str(out), *TINY_PPO, *QUIET)
    assert out.is_dir() and not list(out.iterdir())
    (out / "model.zip").write_bytes(b"precious")  # --force, then a failure: the old run is moved back
    with pytest.raises(RuntimeError, match="boom"):
        _main("--out", str(out), "--force", *TINY_PPO, *QUIET)
    assert [p.name for p in out.parent.iterdir()] == ["run"] and (out / "model.zip").read_bytes() == b"precious"


def test_tiny_run_writes_every_file(ppo_run: Path) -> None:
    run = json.loads((ppo_run / "run.json").read_text())
    assert run["num_timesteps"] == 512 and run["total_timesteps"] == 512
    assert (run["algo"], run["normalize_obs"], run["residual"]) == ("ppo", True, None)
    assert run["sessions"][-1]["status"] == "finished" and run["wall_time_s"] > 0
    assert run["plant"]["base_params"]["pump_speed_rad_s"] == pytest.approx(183.3)
    assert Path(run["tensorboard_dir"]) == ppo_run / "tb" and list((ppo_run / "tb").glob("events.out.tfevents.*"))
    for name in ("model.zip", "model.vecnormalize.pkl", "evaluations.npz", "best_model.zip"):
        assert (ppo_run / name).is_file(), name
    assert not list(ppo_run.rglob("*.tmp")), "atomic writes must not leave temporary files"
    with np.load(ppo_run / "evaluations.npz") as d:
        assert d["timesteps"].tolist() == [128, 256, 384, 512]


def test_a_residual_run_on_the_adaptive_lqi_records_its_task_and_loads_it_back(tmp_path: Path) -> None:
    """``--residual lqi_adaptive``: run.json's residual holds the task (the v1 defaults and --env-kwargs), and
    the loaded agent's base is an AdaptiveLQI built for it (its identifier starts at that box's centre)."""
    from agents.policy import load_agent
    from baselines.lqi import AdaptiveLQI

    out = tmp_path / "run"
    kw = '{"pump_speed_range": [160.0, 200.0], "episode_seconds": 0.5}'
    assert _main("--out", str(out), "--timesteps", "128", "--eval-freq", "0", "--residual", "lqi_adaptive",
                 "--residual-scale", "0.15", "--env-kwargs", kw, *TINY_PPO, *QUIET) == 0  # fmt: skip
    res = json.loads((out / "run.json").read_text())["residual"]
    assert (res["base"], res["scale"], res["gains"]) == ("lqi_adaptive", 0.15, None)
    assert res["task"]["w_precision"] == 1.0 and res["task"]["pump_speed_range"] == [160.0, 200.0]
    ctrl = load_agent(out)
    assert isinstance(ctrl.base, AdaptiveLQI) and ctrl.base.ident.theta0[0] == pytest.approx(180.0)
    assert ctrl.scale == 0.15 and ctrl.name == "ppo_residual"
    a, _ = ctrl.predict(np.zeros((3, 9), np.float32))
    assert a.shape == (3, 1)


def test_checkpoints_are_pruned_by_step_count_keeping_the_newest(ppo_run: Path) -> None:
    folders = ck.checkpoint_folders(ppo_run / "checkpoints")
    assert [s for s, _ in folders] == [384, 512]  # keep 2 of 128, 256, 384, 512
    assert all(ck.is_complete(p) for _, p in folders)
    assert json.loads((ppo_run / "checkpoints" / "latest.json").read_text())["folder"] == "512_steps"


def _fake_checkpoint(directory: Path, steps: int, complete: bool = True) -> Path:
    folder = directory / f"{steps}_steps"
    folder.mkdir(parents=True)
    data = f"model of {steps}".encode()
    (folder / "model.zip").write_bytes(data)
    if complete:
        import hashlib

        files = {"model.zip": {"bytes": len(data), "sha256": hashlib.sha256(data).hexdigest()}}
        (folder / ck.MANIFEST).write_text(json.dumps({"files": files}))
    return folder


def test_prune_orders_by_steps_not_by_name(tmp_path: Path) -> None:
    for steps in (9, 80, 100, 1000):  # by name: 100 < 1000 < 80 < 9
        _fake_checkpoint(tmp_path, steps)
    _fake_checkpoint(tmp_path, 50, complete=False)  # debris older than the newest
    _fake_checkpoint(tmp_path, 2000, complete=False)  # being written: newer than the newest
    ck.prune(tmp_path, keep=2)
    assert [s for s, _ in ck.checkpoint_folders(tmp_path)] == [100, 1000, 2000]
    ck.prune(tmp_path, keep=1)
    assert [s for s, _ in ck.checkpoint_folders(tmp_path)] == [1000, 2000]


def test_find_checkpoint_scans_when_latest_json_is_missing_corrupt_or_stale(tmp_path: Path) -> None:
    for steps in (100, 200):
        _fake_checkpoint(tmp_path, steps)
    _fake_checkpoint(tmp_path, 300, complete=False)
    latest = tmp_path / "latest.json"
    assert ck.find_checkpoint(tmp_path) == (tmp_path / "200_steps", ck.find_checkpoint(tmp_path)[1])
    assert "latest.json is missing" in ck.find_checkpoint(tmp_path)[1]  # type: ignore[operator]
    latest.write_text('{"folder": "200_')
    found, note = ck.find_checkpoint(tmp_path)
    assert found == tmp_path / "200_steps" and str(latest) in note and "unreadable" in note  # type: ignore[operator]
    latest.write_text('{"folder": "300_steps"}')  # incomplete
    found, note = ck.find_checkpoint(tmp_path)
    assert found == tmp_path / "200_steps" and "300_steps, an incomplete or missing folder" in note  # type: ignore[operator]
    latest.write_text('{"folder": "999_steps"}')  # gone
    assert ck.find_checkpoint(tmp_path)[0] == tmp_path / "200_steps"
    latest.write_text('{"folder": "100_steps"}')  # stale
    found, note = ck.find_checkpoint(tmp_path)
    assert found == tmp_path / "200_steps" and "an older checkpoint" in note  # type: ignore[operator]
    latest.write_text('{"folder": "200_steps"}')
    assert ck.find_checkpoint(tmp_path) == (tmp_path / "200_steps", None)
    # a corrupted file inside a checkpoint makes it incomplete
    (tmp_path / "200_steps" / "model.zip").write_bytes(b"model of 20X")
    assert ck.find_checkpoint(tmp_path)[0] == tmp_path / "100_steps"


def test_resume_never_starts_fresh_over_checkpoints(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    out = tmp_path / "run"
    _fake_checkpoint(out / "checkpoints", 128, complete=False)
    assert _main("--out", str(out), "--resume", "--timesteps", "1", "--eval-freq", "0", *TINY_PPO, *QUIET) == 2
    _one_line_error(capsys, str(out), "no complete checkpoint among ['128_steps']", "--force")
    assert (out / "checkpoints" / "128_steps" / "model.zip").is_file()


def test_resume_with_another_algo_names_both(ppo_run: Path, capsys: pytest.CaptureFixture[str]) -> None:
    assert _main("--out", str(ppo_run), "--resume", "--algo", "sac", *QUIET) == 2
    _one_line_error(capsys, "--algo sac", "which is ppo")
    assert _main("--out", str(ppo_run), "--resume", "--n-envs", "3", *QUIET) == 2
    _one_line_error(capsys, "--n-envs 3 differs from the run's 2")


def test_best_model_has_its_own_normalisation_stats(ppo_run: Path) -> None:
    stats = vecnormalize_path(ppo_run / "best_model.zip")
    assert stats.name == "best_model.vecnormalize.pkl" and stats.is_file()
    with stats.open("rb") as fh:
        vn = pickle.load(fh)
    assert vn.obs_rms.count > 1  # statistics of the training run, not fresh ones
    ctrl = load_controller(ppo_run / "best_model.zip")
    assert ctrl.vecnormalize is not None


def test_report_gets_this_agent_only(monkeypatch: pytest.MonkeyPatch, tmp_path: Path) -> None:
    import report.run

    calls: list[tuple[tuple[object, ...], dict[str, object]]] = []

    def fake_report_for_agent(*a: object, **k: object) -> dict[str, object]:
        calls.append((a, k))
        return {}

    monkeypatch.setattr(report.run, "report_for_agent", fake_report_for_agent)
    label = train.agent_label({"algo": "ppo", "residual": "tuned_pid_robust"})
    assert label == "ppo_residual"
    train.write_report(tmp_path / "run" / "model.zip", label, tmp_path / "report", 7)
    (run_dir, out), kw = calls[0]
    # the run folder of this agent, nothing else; the report labels it from its run.json
    assert (run_dir, out, kw["n_plants"]) == (tmp_path / "run", tmp_path / "report", 7)


# ------------------------------------------------------------------------- kill at a random point, resume, same weights
KILL_CASES = {
    "ppo": ["--timesteps", "1024", "--hp", "n_steps=128", "--hp", "batch_size=64", "--hp", "n_epochs=2",
            "--n-envs", "2", "--checkpoint-freq", "256", "--eval-freq", "256"],
    "sac": ["--algo", "sac", "--timesteps", "300", "--hp", "learning_starts=50", "--hp", "batch_size=32",
            "--hp", "buffer_size=1000", "--checkpoint-freq", "75", "--eval-freq", "150"],
    # issue 26's fields: the incremental action (the hold base), n-step returns, an entropy target (not gSDE: README)
    "sac_hold": ["--algo", "sac", "--residual", "hold", "--residual-scale", "0.1", "--timesteps", "320",
                 "--hp", "learning_starts=64", "--hp", "batch_size=32", "--hp", "buffer_size=1000", "--hp", "n_steps=3",
                 "--hp", "train_freq=4", "--hp", "gradient_steps=4",
                 "--hp", "target_entropy=-3", "--checkpoint-freq", "80", "--eval-freq", "160"],
}  # fmt: skip


def _launch(out: Path, *argv: str) -> subprocess.Popen[bytes]:
    cmd = [sys.executable, str(ROOT / "train.py"), "--out", str(out), *argv, "--no-report", "--no-progress"]
    return subprocess.Popen(cmd, cwd=ROOT, stderr=subprocess.PIPE)


def _wait_for(path: Path, proc: subprocess.Popen[bytes]) -> float:
    while not path.exists():
        assert proc.poll() is None, proc.stderr.read().decode() if proc.stderr else ""
        time.sleep(0.02)
    return time.monotonic()


def _all_tensors(model: object) -> dict[str, torch.Tensor]:
    """Every parameter and every optimiser moment of a PPO or SAC model, by name."""
    tensors = dict(model.policy.state_dict())  # type: ignore[attr-defined]
    if getattr(model, "log_ent_coef", None) is not None:
        tensors["log_ent_coef"] = model.log_ent_coef.detach()  # type: ignore[attr-defined]
    names = ["policy.optimizer"] if hasattr(model.policy, "optimizer") else []  # type: ignore[attr-defined]
    names += ["actor.optimizer", "critic.optimizer", "ent_coef_optimizer"]
    for name in names:
        obj: object = model
        for part in name.split("."):
            obj = getattr(obj, part, None)
        if obj is not None:
            for i, st in obj.state_dict()["state"].items():  # type: ignore[attr-defined]
                tensors |= {f"{name}.{i}.{k}": v for k, v in st.items() if isinstance(v, torch.Tensor)}
    return tensors


def _finished(out: Path) -> bool:
    """Whether the run in ``out`` recorded a finished last session in its run.json."""
    try:
        sessions = json.loads((out / "run.json").read_text()).get("sessions", [])
    except (OSError, ValueError):
        return False
    return bool(sessions) and sessions[-1].get("status") == "finished"


@pytest.mark.slow
@pytest.mark.parametrize("algo", ["ppo", "sac", "sac_hold"])
def test_killed_and_resumed_run_ends_with_the_same_weights(tmp_path: Path, algo: str) -> None:
    argv = [*KILL_CASES[algo], "--n-eval-episodes", "1", "--vec", "dummy"]
    straight = tmp_path / "straight"
    proc = _launch(straight, *argv)
    t_first = _wait_for(straight / "checkpoints" / ck.LATEST, proc)
    assert proc.wait(timeout=300) == 0
    span = time.monotonic() - t_first  # how long the run went on after its first checkpoint

    rng = random.Random()
    seed = rng.randrange(2**31)
    delay = random.Random(seed).uniform(0.0, 0.7 * span)
    killed = tmp_path / "killed"
    for _attempt in range(3):  # on a loaded machine the run may finish before the kill: retry sooner
        shutil.rmtree(killed, ignore_errors=True)
        proc = _launch(killed, *argv)
        _wait_for(killed / "checkpoints" / ck.LATEST, proc)
        time.sleep(delay)
        proc.send_signal(signal.SIGKILL)
        # killed, and before the run recorded its end (a kill during the exit would leave nothing to resume)
        if proc.wait(timeout=60) == -signal.SIGKILL and not _finished(killed):
            break
        delay /= 4
    else:
        pytest.fail("could not kill the run before it finished")
    at = json.loads((killed / "checkpoints" / ck.LATEST).read_text())["num_timesteps"]
    if algo == "sac":  # also resume through a corrupt latest.json: the scan finds the newest complete checkpoint
        (killed / "checkpoints" / ck.LATEST).write_text("{garbage")
    r = subprocess.run(
        [sys.executable, str(ROOT / "train.py"), "--out", str(killed), "--resume", "--no-report", "--no-progress"],
        capture_output=True, text=True, cwd=ROOT, timeout=300,
    )  # fmt: skip
    assert r.returncode == 0, r.stderr
    if algo == "sac":
        assert f"{killed / 'checkpoints' / ck.LATEST} is unreadable" in r.stderr
    a, b = load_model(straight / "model.zip"), load_model(killed / "model.zip")
    ta, tb = _all_tensors(a), _all_tensors(b)
    differ = [k for k in ta if not torch.equal(ta[k], tb[k])]
    assert not differ, f"kill after {delay:.2f} s (seed {seed}, checkpoint {at}): {differ}"
    assert any(".exp_avg" in k for k in ta) and ta.keys() == tb.keys()
    with np.load(straight / "evaluations.npz") as da, np.load(killed / "evaluations.npz") as db:
        assert np.array_equal(da["timesteps"], db["timesteps"]) and np.array_equal(da["results"], db["results"])
    run = json.loads((killed / "run.json").read_text())
    assert [s["status"] for s in run["sessions"]] == ["killed", "finished"]
    assert run["wall_time_s"] == pytest.approx(sum(s["wall_time_s"] for s in run["sessions"]), abs=0.2)


# --------------------------------------------------------------------------- loading bad model files
def test_corrupt_model_file_gives_a_clear_error(tmp_path: Path) -> None:
    bad = tmp_path / "model.zip"
    bad.write_bytes(b"this is not a zip file")
    with pytest.raises(ValueError, match="model.zip"):
        load_model(bad)
    with pytest.raises(ValueError, match="does not exist"):
        load_model(tmp_path / "missing.zip")


def test_truncated_and_mismatched_models_give_clear_errors(tmp_path: Path) -> None:
    venv = make_vec_env("Pendulum-v1", 1, 0)
    model = make_model("ppo", venv, seed=0)
    path = save_agent(model, tmp_path / "pendulum.zip")
    # A valid SB3 file of another env: observation shape (3,) instead of (9,).
    with pytest.raises(ValueError, match=r"pendulum\.zip.*observation shape"):
        load_controller(path)
    # Loading it as the wrong algorithm.
    with pytest.raises(ValueError, match="pendulum.zip"):
        load_model(path, algo="sac")
    # A zip whose parameters are cut short.
    with zipfile.ZipFile(path) as zf:
        members = {n: zf.read(n) for n in zf.namelist()}
    broken = tmp_path / "broken.zip"
    with zipfile.ZipFile(broken, "w") as zf:
        for n, data in members.items():
            zf.writestr(n, data[: len(data) // 3] if n == "policy.pth" else data)
    with pytest.raises(ValueError, match="broken.zip"):
        load_model(broken)
    # Corrupt normalisation statistics beside a model.
    vecnormalize_path(path).write_bytes(b"\x80garbage")
    from agents.factory import load_vecnormalize

    with pytest.raises(ValueError, match="vecnormalize"):
        load_vecnormalize(path)
    assert not os.path.exists(str(path) + ".tmp")


def test_native_vec_trains_with_the_itae_shaping(tmp_path: Path) -> None:
    # --vec native (hydro_gym.sb3) under the default PPO config, whose ITAE-like shaping reads infos
    out = tmp_path / "native"
    # with evaluation on: SB3 syncs the normalisation stats through the same wrapper stack (it raised here)
    rc = train.main(["--timesteps", "512", "--n-envs", "4", "--vec", "native", "--hp", "n_steps=128",
                     "--eval-freq", "256", "--n-eval-episodes", "1", "--out", str(out), "--no-report"])  # fmt: skip
    assert rc == 0
    run = json.loads((out / "run.json").read_text())
    assert run["settings"]["vec"] == "native" and run["num_timesteps"] >= 512
