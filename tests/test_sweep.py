"""sweep.py: the metric, the search-space syntax, the trial's train.Args, the checks before Ray starts, and
(slow) a 2-trial local sweep with a kill, a restore, the result tables and --export-best, and every command
of docs/ZOO_AND_SWEEPS.md and of sweep.py's docstring on a tiny budget. Needs the ``sweep`` extra."""

from __future__ import annotations

import csv
import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

import sweep  # noqa: E402
import train  # noqa: E402

# A PPO that trains in seconds: 2 envs x 64 steps per rollout, one epoch.
TINY = [
    "--set", "algo=ppo", "--set", "n_envs=2", "--set", "eval_freq=512", "--set", "n_eval_episodes=1",
    "--set", "hp.n_steps=64", "--set", "hp.batch_size=64", "--set", "hp.n_epochs=1",
]  # fmt: skip


def test_split_values_keeps_lists():
    assert sweep._split_values("1e-4,3e-4") == [1e-4, 3e-4]
    assert sweep._split_values("[32,32],[64,64]") == [[32, 32], [64, 64]]
    assert sweep._split_values("ppo,sac") == ["ppo", "sac"]


def test_trial_args_map_keys_to_train_args(tmp_path):
    config = {"algo": "SAC", "seed": 3, "timesteps": 100, "hp.learning_rate": 1e-3, "hp.net_arch": [32, 32],
              "env.w_overshoot": 2.0, "residual": "tuned_pid"}  # fmt: skip
    args = sweep.trial_args(config, tmp_path)
    assert (args.algo, args.seed, args.timesteps, args.residual) == ("sac", 3, 100, "tuned_pid")
    assert args.hp == ["learning_rate=0.001", "net_arch=[32, 32]"]
    assert json.loads(args.env_kwargs) == {"w_overshoot": 2.0}
    assert args.out == str(tmp_path / "agent") and args.resume and not args.report
    assert args.tb_dir == str(tmp_path / "tb")  # the documented <trial folder>/tb, not <trial folder>/agent/tb
    with pytest.raises(ValueError, match="unknown sweep key"):
        sweep.trial_args({"learning_rate": 1e-3}, tmp_path)


def test_a_trial_without_algo_trains_ppo(tmp_path):
    """Reproduction: without --set algo=... every trial failed with "unknown algorithm 'none'"."""
    args = sweep.trial_args({"seed": 1}, tmp_path)
    assert args.algo is None
    assert train.plan(args).settings["algo"] == "ppo"


@pytest.mark.parametrize(
    ("argv", "needle"),
    [
        (["--set", "hp.gamma=2"], "the trial hp.gamma=2: --hp gamma must be in (0, 1], got 2.0"),
        (["--grid", "algo=ppo,dqn"], "the trial algo='dqn': --algo 'dqn' is not one of ppo, sac"),
        (["--grid", "seed=0,1", "--set", "env_id=HydroSpeed-v9"], "the HydroSpeed ids: HydroSpeed-v0, HydroSpeed-v1"),
        (["--sample", "hp.learning_rate=uniform:-1:1e-3"], "the trial hp.learning_rate=-1: --hp learning_rate must"),
        (["--set", "lerning_rate=1"], "unknown sweep key 'lerning_rate'"),
        ([], "no experiment at"),
    ],
)
def test_bad_trials_are_one_line_errors_before_ray_starts(tmp_path, capsys, argv, needle):
    ray = pytest.importorskip("ray")
    assert sweep.main(["--storage-path", str(tmp_path), "--name", "bad", *argv]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and err.startswith("sweep.py: error: ") and needle in err, err
    assert not ray.is_initialized() and not list(tmp_path.iterdir())


def test_param_space_grid_and_samplers():
    pytest.importorskip("ray.tune")
    space = sweep.param_space(["seed=0,1"], ["algo=ppo"], ["hp.learning_rate=loguniform:1e-5:1e-3"])
    assert space["algo"] == "ppo"
    assert space["seed"] == {"grid_search": [0, 1]}
    assert type(space["hp.learning_rate"]).__name__ == "Float"


# --------------------------------------------------------------------------- end to end (slow)
def _sweep_cmd(storage: Path, *extra: str) -> list[str]:
    return [sys.executable, str(ROOT / "sweep.py"), "--storage-path", str(storage), "--name", "t", "--num-cpus", "2",
            *extra]  # fmt: skip


def _env() -> dict[str, str]:
    env = dict(os.environ)
    env.update(OMP_NUM_THREADS="1", RAY_USAGE_STATS_ENABLED="0", PYTHONPATH=str(ROOT))
    return env


@pytest.mark.slow
def test_sweep_two_trials_killed_restored_and_exported(tmp_path):
    pytest.importorskip("ray.tune")
    storage = tmp_path / "sweeps"
    cmd = _sweep_cmd(storage, "--grid", "seed=0,1", "--set", "timesteps=4096", "--set", "checkpoint_freq=512", *TINY)
    # ---- start, and interrupt as soon as a trial has written a train.py checkpoint ----
    proc = subprocess.Popen(cmd, cwd=ROOT, env=_env(), start_new_session=True,
                            stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)  # fmt: skip
    deadline = time.time() + 600
    while time.time() < deadline and proc.poll() is None:
        if list(storage.glob("t/*/agent/checkpoints/latest.json")):
            break
        time.sleep(1.0)
    interrupted = proc.poll() is None
    if interrupted:
        proc.send_signal(signal.SIGINT)  # Ctrl+C: Tune saves the experiment state and stops
        try:
            proc.wait(timeout=120)
        except subprocess.TimeoutExpired:
            os.killpg(proc.pid, signal.SIGKILL)  # the process group this test started
            proc.wait()
    first = proc.stdout.read() if proc.stdout else ""
    assert proc.returncode != 0 or not interrupted  # an interrupted sweep says so (exit 2: trials unfinished)
    assert (storage / "t" / "tuner.pkl").is_file(), first[-3000:]
    # ---- the same command again: restores the experiment and finishes it ----
    again = subprocess.run(cmd, cwd=ROOT, env=_env(), capture_output=True, text=True, timeout=900)
    assert again.returncode == 0, again.stdout[-3000:] + again.stderr[-3000:]
    assert "restoring the experiment" in again.stderr
    with (storage / "t" / "results.csv").open() as fh:
        rows = list(csv.DictReader(fh))
    assert sorted(r["seed"] for r in rows) == ["0", "1"] and all(r["status"] == "OK" for r in rows)
    for r in rows:
        assert float(r["num_timesteps"]) >= 4096 and np.isfinite(float(r["itae"])) and float(r["itae"]) > 0
        assert float(r["rms_action_change"]) >= 0.0 and float(r["overshoot_pct"]) >= 0.0
    assert "| trial_id |" in (storage / "t" / "results.md").read_text()
    # at least one trial went on from train.py's checkpoint written before the interruption, not from step 0
    assert interrupted, "the sweep finished before the test could interrupt it: raise timesteps"
    runs = {p.parts[-3]: json.loads(p.read_text()) for p in storage.glob("t/*/agent/run.json")}
    resumed = {k: r for k, r in runs.items() if r.get("resumed_from")}
    assert resumed, [r.get("resumed_from") for r in runs.values()]
    # a resumed trial's wall time counts every training session (it counted the last one only), plus evaluation
    for row in rows:
        trial = next(k for k in runs if row["trial_id"] in k)  # Tune's folder name holds the trial id
        train_s = sum(s["wall_time_s"] for s in runs[trial]["sessions"])
        assert train_s <= float(row["wall_time_s"]) <= train_s + 120, (trial, row["wall_time_s"], train_s)
    # TensorBoard logs where the docs say: <trial folder>/tb
    for trial in runs:
        assert list((storage / "t" / trial / "tb").glob("events.out.tfevents.*")), trial
        assert not (storage / "t" / trial / "agent" / "tb").exists()
    # ---- --export-best on the finished experiment: no training, the best agent copied and loadable ----
    dest = tmp_path / "best"
    exp = subprocess.run(_sweep_cmd(storage, "--export-best", str(dest)), cwd=ROOT, env=_env(),
                         capture_output=True, text=True, timeout=600)  # fmt: skip
    assert exp.returncode == 0, exp.stdout[-3000:] + exp.stderr[-3000:]
    assert {"model.zip", "model.vecnormalize.pkl", "run.json", "sweep_trial.json"} <= {p.name for p in dest.iterdir()}
    best = json.loads((dest / "sweep_trial.json").read_text())
    assert best["metrics"]["itae"] == pytest.approx(min(float(r["itae"]) for r in rows), rel=1e-6)
    from agents.policy import load_controller

    action, _ = load_controller(dest / "model.zip").predict(np.zeros(9, np.float32))
    assert np.asarray(action).shape == (1,)


# --------------------------------------------------------------------------- the documented commands (slow)
#: What makes a documented command tiny: one PPO rollout (2 envs x 64 steps; SAC: 64 steps of 2 envs), no
#: evaluation during training. Appended after the command's own --set, so these win.
TINY_ANY = ["--set", "timesteps=128", "--set", "n_envs=2", "--set", "eval_freq=0", "--set", "checkpoint_freq=128"]


def _documented_commands() -> tuple[list[str], list[str]]:
    """``python sweep.py ...`` lines of docs/ZOO_AND_SWEEPS.md's sweep section and of sweep.py's docstring."""
    doc = (ROOT / "docs" / "ZOO_AND_SWEEPS.md").read_text()
    section = doc[doc.index("## Sweeps on Ray Tune") :]
    section = section[: section.index("\n## ", 5)]

    def commands(text: str) -> list[str]:
        lines = [ln.split("#")[0].strip() for ln in text.splitlines()]
        return [ln for ln in lines if ln.startswith("python sweep.py")]

    return commands(section), commands(sweep.__doc__ or "")


def test_the_docs_and_the_docstring_show_the_same_commands():
    in_docs, in_docstring = _documented_commands()
    assert in_docs and set(in_docs) <= set(in_docstring) | {c for c in in_docs if "--address" in c}
    assert not any("python -m agents.sweep" in t for t in ((ROOT / "docs" / "ZOO_AND_SWEEPS.md").read_text(),
                                                            (ROOT / "README.md").read_text()))  # fmt: skip


@pytest.mark.slow
def test_every_documented_command_runs_on_a_tiny_budget(tmp_path):
    """Each ``python sweep.py`` command of the docs and the docstring, in the docstring's order, with
    ``--storage-path`` in tmp, 2 CPUs and a tiny budget; the cluster ones (``--address``) need a cluster."""
    pytest.importorskip("ray.tune")
    in_docs, in_docstring = _documented_commands()
    storage = tmp_path / "sweeps"
    ran: list[str] = []
    for line in in_docstring:
        if "--address" in line:
            continue
        argv = line.split()[2:]
        if "--export-best" in argv:
            argv[argv.index("--export-best") + 1] = str(tmp_path / "best")
        new = any(a in argv for a in ("--grid", "--set", "--sample"))
        cmd = [sys.executable, str(ROOT / "sweep.py"), *argv, "--storage-path", str(storage), "--num-cpus", "2",
               *(TINY_ANY if new else [])]  # fmt: skip
        r = subprocess.run(cmd, cwd=ROOT, env=_env(), capture_output=True, text=True, timeout=900)
        assert r.returncode == 0, (line, r.stdout[-3000:] + r.stderr[-3000:])
        ran.append(line)
    assert set(in_docs) - {c for c in in_docs if "--address" in c} <= set(ran)
    counts = {"seeds_algos": 6, "lr_wos": 4, "lr_search": 4}
    for name, n in counts.items():
        with (storage / name / "results.csv").open() as fh:  # the documented results folder
            rows = list(csv.DictReader(fh))
        assert len(rows) == n and all(r["status"] == "OK" for r in rows), (name, rows)
        assert (storage / name / "results.md").is_file()
        trials = [p for p in (storage / name).iterdir() if (p / "agent" / "run.json").is_file()]
        assert len(trials) == n, name
        for trial in trials:
            assert list((trial / "tb").glob("events.out.tfevents.*")), trial  # the documented TensorBoard folder
            run = json.loads((trial / "agent" / "run.json").read_text())
            assert run["algo"] in ("ppo", "sac") and run["num_timesteps"] >= 128
        if name != "seeds_algos":  # no algo given: PPO, as train.py
            assert {json.loads((t / "agent" / "run.json").read_text())["algo"] for t in trials} == {"ppo"}
    assert (tmp_path / "best" / "model.zip").is_file()
