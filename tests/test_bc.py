"""The MPC warm-start pilot (agents/bc.py): a tiny collect -> fit -> DAgger -> fine-tune chain, and its refusals."""

from __future__ import annotations

import numpy as np
import pytest

from agents import bc


def test_training_seeds_only():
    """Demonstrations must come from env seeds below 100 000 (the report's and design seeds stay unseen)."""
    with pytest.raises(SystemExit, match="below 100000"):
        bc.collect(4, 1, 31_000_000)


@pytest.mark.slow
def test_collect_fit_dagger_finetune_chain(tmp_path):
    """Every stage runs on a tiny budget, the fitted actor imitates its labels better than the untrained one,
    the run loads with the report's loader, and an existing output is refused, never overwritten."""
    from report.registry import load_controller

    demo = tmp_path / "demo.npz"
    assert bc.main(["collect", "--out", str(demo), "--n-envs", "4", "--steps", "30", "--seed", "50000"]) == 0
    d = np.load(demo)
    assert d["obs"].shape == (120, 11) and d["act"].shape == (120,)
    np.testing.assert_array_equal(d["act"], d["applied"])  # the MPC drove
    before = demo.read_bytes()
    with pytest.raises(SystemExit, match="exists"):
        bc.main(["collect", "--out", str(demo), "--n-envs", "4", "--steps", "30", "--seed", "50000"])
    assert demo.read_bytes() == before

    run = tmp_path / "bc0"
    bc.main(["fit", "--data", str(demo), "--out", str(run), "--epochs", "40", "--batch", "32"])
    actor = bc.PolicyActor(run)
    mse = float(np.mean((actor(d["obs"])[:, 0] - d["act"]) ** 2))
    assert mse < float(np.mean(d["act"] ** 2)), mse  # learned something beyond predicting zero
    ctrl = load_controller(str(run / "model.zip"))
    a, _ = ctrl.predict(d["obs"][:2, :9])
    assert np.asarray(a).shape == (2, 1)

    dag = tmp_path / "dagger1.npz"
    bc.main(["collect", "--out", str(dag), "--policy", str(run), "--n-envs", "4", "--steps", "20", "--seed", "60000"])
    assert not np.array_equal(np.load(dag)["act"], np.load(dag)["applied"])  # the policy drove, the MPC labelled
    ft = tmp_path / "ft"
    bc.main(["finetune", "--init", str(run), "--out", str(ft), "--timesteps", "2048", "--critic-warmup", "1024"])
    assert (ft / "model.zip").is_file() and (ft / "run.json").is_file()
    with pytest.raises(SystemExit, match="exists"):
        bc.main(["fit", "--data", str(demo), "--out", str(run)])
