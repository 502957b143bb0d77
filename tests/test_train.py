"""train.py end to end on a tiny budget (fresh, resume), and loading bad model files."""

from __future__ import annotations

import json
import sys
import zipfile
from pathlib import Path

import numpy as np
import pytest

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

import train  # noqa: E402
from agents.factory import load_model, make_model, make_vec_env, save_agent, vecnormalize_path  # noqa: E402
from agents.policy import load_controller  # noqa: E402

# A PPO small enough to train in seconds: 2 envs x 64 steps per rollout.
TINY_PPO = ["--hp", "n_steps=64", "--hp", "batch_size=64", "--hp", "n_epochs=1", "--n-envs", "2"]


def _run(tmp_path: Path, *extra: str) -> Path:
    out = tmp_path / "agent"
    argv = [
        "--out",
        str(out),
        "--runs-dir",
        str(tmp_path / "runs"),
        "--eval-freq",
        "128",
        "--n-eval-episodes",
        "1",
        "--checkpoint-freq",
        "128",
        "--no-report",
        "--no-progress",
        *extra,
    ]
    assert train.main(argv) == 0
    return out


def test_args_cli_has_a_help_line_per_field() -> None:
    docs = train._field_docs(train.Args)
    import dataclasses

    assert set(docs) == {f.name for f in dataclasses.fields(train.Args)}
    args = train.parse_args(["--algo", "SAC", "--timesteps", "7", "--no-report", "--hp", "gamma=0.9"])
    assert (args.algo, args.timesteps, args.report, args.hp) == ("sac", 7, False, ["gamma=0.9"])
    with pytest.raises(SystemExit):
        train.parse_args(["--algo", "dqn"])


def test_train_then_resume_continues_the_step_count(tmp_path: Path) -> None:
    out = _run(tmp_path, "--timesteps", "256", *TINY_PPO)
    run = json.loads((out / "run.json").read_text())
    assert run["num_timesteps"] == 256  # 2 rollouts of 2 x 64 steps, exactly
    assert run["plant"]["base_params"]["pump_speed_rad_s"] == pytest.approx(183.3)
    tb = Path(run["tensorboard_dir"])
    assert tb.parent == tmp_path / "runs" and tb.name.startswith("HydroSpeed-v0__ppo__0__")
    assert list(tb.glob("events.out.tfevents.*")), "TensorBoard event file missing"
    for name in ("model.zip", "model.vecnormalize.pkl", "evaluations.npz", "best_model.zip"):
        assert (out / name).is_file(), name
    latest = json.loads((out / "checkpoints" / "latest.json").read_text())
    assert latest["num_timesteps"] == 256
    assert not list(out.rglob(".*.tmp")), "atomic writes must not leave temporary files"

    out2 = _run(tmp_path, "--timesteps", "512", "--resume", *TINY_PPO)
    run2 = json.loads((out2 / "run.json").read_text())
    assert run2["num_timesteps"] == 512  # continued from 256, not restarted from 0
    assert run2["resumed_from"].endswith("256_steps")
    with np.load(out2 / "evaluations.npz") as d:
        steps = d["timesteps"].tolist()
    assert steps == sorted(steps) and steps[0] <= 256 < steps[-1]  # the curve keeps its first part
    assert json.loads((out2 / "checkpoints" / "latest.json").read_text())["num_timesteps"] == 512

    ctrl = load_controller(out2 / "model.zip")
    assert ctrl.vecnormalize is not None  # the PPO config normalises observations
    a, state = ctrl.predict(np.zeros(9, dtype=np.float32))
    assert a.shape == (1,) and state is None and -1.0 <= float(a[0]) <= 1.0
    batch, _ = ctrl.predict(np.zeros((4, 9), dtype=np.float32))
    assert batch.shape == (4, 1)


@pytest.mark.slow
def test_sac_resume_restores_the_replay_buffer(tmp_path: Path) -> None:
    hp = ["--algo", "sac", "--hp", "learning_starts=50", "--hp", "batch_size=32"]
    out = _run(tmp_path, "--timesteps", "150", *hp)
    ckpt = train.latest_checkpoint(out)
    assert ckpt is not None and (ckpt / "replay_buffer.pkl").is_file()
    out = _run(tmp_path, "--timesteps", "300", "--resume", *hp)
    assert json.loads((out / "run.json").read_text())["num_timesteps"] == 300
    model = load_model(out / "checkpoints" / "300_steps" / "model.zip")
    model.load_replay_buffer(out / "checkpoints" / "300_steps" / "replay_buffer.pkl")
    assert model.replay_buffer.size() == 300  # the 150 steps before the resume were kept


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
