"""RecurrentPPO through train.py: the controller's per-row memory, safe loading, exact resume (tiny budgets)."""

from __future__ import annotations

import json
import shutil
from pathlib import Path
from typing import Any

import gymnasium
import numpy as np
import pytest
import torch
from sb3_contrib import RecurrentPPO

import hydro_gym  # noqa: F401  (registers the ids)
import train
from agents import checkpoint as ck
from agents.factory import detect_algo, load_model, make_model, make_vec_env
from agents.policy import RecurrentController, load_agent
from agents.safe import read_policy
from hydro_gym.controllers import rollout

# 2 native envs x 32 steps a rollout, one epoch: seconds per run
TINY = ["--algo", "recurrent_ppo", "--n-envs", "2", "--hp", "n_steps=32", "--hp", "batch_size=32",
        "--hp", "n_epochs=1", "--hp", "lstm_hidden_size=8", "--hp", "net_arch=[8]"]  # fmt: skip
QUIET = ["--no-report", "--no-progress", "--n-eval-episodes", "1"]


def _tiny_model() -> Any:
    """An untrained RecurrentPPO on the bare env (random weights: an LSTM whose state matters)."""
    venv = make_vec_env("HydroSpeed-v1", 2, 0)
    cfg = train.plan_lib.config_for("recurrent_ppo", lstm_hidden_size=8, net_arch=(8,), n_steps=16, batch_size=16)
    return make_model("recurrent_ppo", venv, 0, cfg)


def _obs(k: int, n: int) -> np.ndarray:
    return np.random.default_rng(500 + k).normal(0.0, 0.5, size=(n, 9)).astype(np.float32)


@pytest.fixture(scope="module")
def tiny_run(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A tiny RecurrentPPO trained by train.py: 4 rollouts of 2 native envs, a checkpoint every rollout."""
    out = tmp_path_factory.mktemp("rppo") / "run"
    assert train.main(["--out", str(out), "--timesteps", "256", "--checkpoint-freq", "64", "--eval-freq", "128",
                       "--keep-checkpoints", "4", *TINY, *QUIET]) == 0  # fmt: skip
    return out


# --------------------------------------------------------------------------- the controller's memory
def test_a_batch_acts_as_each_row_alone_and_a_row_reset_starts_that_row_afresh() -> None:
    model = _tiny_model()
    batch = RecurrentController(model)
    alone = [RecurrentController(model) for _ in range(3)]
    batch.reset()
    for c in alone:
        c.reset()
    for k in range(12):
        if k == 6:  # row 1 starts a new episode: only its memory is forgotten
            batch.reset(np.array([False, True, False]))
            alone[1].reset()
        obs = _obs(k, 3)
        got = batch.predict(obs)[0]
        want = np.stack([c.predict(obs[i])[0] for i, c in enumerate(alone)])
        # a batched LSTM step and a single-row one round alike to float32 (tolerance: 1e-6 of a unit action)
        np.testing.assert_allclose(got, want, rtol=0, atol=1e-6, err_msg=f"step {k}")


def test_the_memory_matters_and_reset_or_episode_start_forgets_it() -> None:
    model = _tiny_model()
    ctrl = RecurrentController(model)
    first = ctrl.predict(_obs(0, 4))[0]
    again = ctrl.predict(_obs(0, 4))[0]
    assert np.abs(again - first).max() > 1e-4  # the same observation, another memory: another action
    ctrl.reset()
    np.testing.assert_array_equal(ctrl.predict(_obs(0, 4))[0], first)  # reset(): every row from zeros
    ctrl.predict(_obs(0, 4), episode_start=np.array([False, False, True, False]))
    ctrl.reset()
    ctrl.predict(_obs(0, 4))
    # episode_start through predict forgets exactly that row, as reset(mask) does
    a = ctrl.predict(_obs(1, 4), episode_start=np.array([False, False, True, False]))[0]
    ctrl.reset()
    ctrl.predict(_obs(0, 4))
    ctrl.reset(np.array([False, False, True, False]))
    b = ctrl.predict(_obs(1, 4))[0]
    np.testing.assert_array_equal(a, b)
    fresh = RecurrentController(model)
    np.testing.assert_array_equal(a[2], fresh.predict(_obs(1, 4)[2])[0])  # row 2 as if it had just started
    assert np.abs(a[[0, 1, 3]] - fresh.predict(_obs(1, 4))[0][[0, 1, 3]]).max() > 1e-4  # the others remember


def test_a_critic_cannot_read_two_lstms() -> None:
    with pytest.raises(ValueError, match="^shared_lstm and enable_critic_lstm cannot both be true"):
        train.plan_lib.config_for("recurrent_ppo", shared_lstm=True, enable_critic_lstm=True)


# --------------------------------------------------------------------------- safe loading
def test_a_trained_model_loaded_safely_acts_exactly_as_sb3s_own(tiny_run: Path) -> None:
    assert detect_algo(tiny_run / "model.zip") == "recurrent_ppo"
    ctrl = load_agent(tiny_run)  # the safe files only
    assert isinstance(ctrl.policy, RecurrentController) and type(ctrl.policy.model).__name__ == "SafePolicy"
    sb3 = load_model(tiny_run / "model.zip")
    assert isinstance(sb3, RecurrentPPO)
    _, stats = read_policy(tiny_run / "model.policy.json")
    # the reference: SB3's model on the agent's own env (features wrapper), its state threaded by hand
    spec = ctrl.files.agent
    env = spec.env_fn()()
    obs, _ = env.reset(seed=7)
    state, start, want = None, np.ones(1, dtype=bool), []
    for _ in range(400):
        o = stats.normalize_obs(np.asarray(obs, dtype=np.float32)[None])
        action, state = sb3.predict(o, state=state, episode_start=start, deterministic=True)
        start = np.zeros(1, dtype=bool)
        want.append(float(action[0, 0]))
        obs, _, terminated, truncated, _ = env.step(action[0])
        if terminated or truncated:
            break
    got = rollout(gymnasium.make(spec.env_id, **dict(spec.task)), ctrl, seed=7)["action"][: len(want)]
    np.testing.assert_array_equal(got, np.clip(want, -1.0, 1.0))  # bit for bit


def test_a_record_with_an_oversized_lstm_is_refused_naming_the_file(tiny_run: Path, tmp_path: Path) -> None:
    dst = tmp_path / "run"
    shutil.copytree(tiny_run, dst)
    rec = json.loads((dst / "model.policy.json").read_text())
    rec["policy_kwargs"]["lstm_hidden_size"] = 10**6
    (dst / "model.policy.json").write_text(json.dumps(rec))
    with pytest.raises(ValueError, match=r"model\.policy\.json: lstm_hidden_size 1000000 is not an integer"):
        load_agent(dst)


# --------------------------------------------------------------------------- exact resume
def _tensors(model: Any) -> dict[str, torch.Tensor]:
    out = dict(model.policy.state_dict())
    for i, st in model.policy.optimizer.state_dict()["state"].items():
        out |= {f"adam.{i}.{k}": v for k, v in st.items() if isinstance(v, torch.Tensor)}
    return out


def test_a_run_resumed_from_a_checkpoint_mid_episode_equals_the_uninterrupted_run(
    tiny_run: Path, tmp_path: Path
) -> None:
    """The checkpoint after 2 of 4 rollouts falls mid-episode (400-step episodes, 32-step rollouts): the LSTM
    states of the training envs are not zero there, and sb3-contrib's zip leaves them out."""
    resumed = tmp_path / "resumed"
    shutil.copytree(tiny_run, resumed)
    folders = ck.checkpoint_folders(resumed / "checkpoints")
    assert [s for s, _ in folders] == [64, 128, 192, 256]
    memory = ck.load_state(folders[1][1])["memory"]
    assert memory is not None and float(memory[0][0].abs().max()) > 0.0
    for _, f in folders[2:]:
        shutil.rmtree(f)
    (resumed / "checkpoints" / ck.LATEST).unlink()
    for name in ("model.zip", "evaluations.npz"):
        (resumed / name).unlink()
    assert train.main(["--out", str(resumed), "--resume", "--no-report", "--no-progress"]) == 0
    a, b = _tensors(load_model(tiny_run / "model.zip")), _tensors(load_model(resumed / "model.zip"))
    assert a.keys() == b.keys() and any(k.startswith("adam.") for k in a)
    differ = [k for k in a if not torch.equal(a[k], b[k])]
    assert not differ, differ
