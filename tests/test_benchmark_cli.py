"""hydro_gym.benchmark: evaluate and its command line (JSON keys, the user's row among the shipped ones)."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

from hydro_gym.benchmark import QUICK_EPISODES, SUITE_NAMES, evaluate, leaderboard, suite_set
from hydro_gym.benchmark.cli import main

CTRL = """
import numpy as np

class P:
    def predict(self, obs, state=None, episode_start=None, deterministic=True):
        o = np.asarray(obs, dtype=np.float32)
        return np.clip(8.0 * o[..., :1], -1, 1), state

def make(cfg):
    return P()
"""


def test_the_quick_variant_is_the_first_episodes_of_every_suite():
    full, quick = suite_set("standard"), suite_set("quick")
    assert list(full) == list(quick) == list(SUITE_NAMES)
    for name in SUITE_NAMES:
        n = min(QUICK_EPISODES, len(full[name].episodes))
        assert quick[name].seeds == full[name].seeds[:n] and len(quick[name].episodes) == n
        assert quick[name].digest() != full[name].digest() or len(full[name].episodes) == n


def test_the_cli_writes_a_scorecard_with_a_row_among_the_shipped_ones(tmp_path, capsys):
    f = tmp_path / "my_ctrl.py"
    f.write_text(CTRL)
    out = tmp_path / "card.json"
    assert main([f"{f}:make", "--suite", "quick", "--out", str(out), "--no-progress"]) == 0
    text = out.read_text()
    card = json.loads(text, parse_constant=lambda c: pytest.fail(f"the card holds {c}: not strict JSON"))
    assert "NaN" not in text and set(card["suites"]) == set(SUITE_NAMES)
    for s in card["suites"].values():
        assert {"metrics", "ceiling_ratio", "n"} <= set(s) and math.isfinite(s["metrics"]["itae"])
    names = [r["controller"] for r in card["leaderboard"]]
    assert "my_ctrl" in names and "make" not in names  # the row is named by the file, not the factory
    shipped = {r["controller"] for r in leaderboard()["rows"] if r["variant"] == "quick" and r["suite"] == "heldout"}
    assert shipped <= set(names)
    if shipped:  # a shipped leaderboard for these episodes: every suite has a ceiling ratio
        assert all(s["ceiling_ratio"] is not None for s in card["suites"].values())
    assert "heldout, best first" in capsys.readouterr().out
    # refuse to overwrite, one-line errors and exit 2 for bad input
    assert main([f"{f}:make", "--suite", "quick", "--out", str(out), "--no-progress"]) == 2
    assert "exists (pass --force" in capsys.readouterr().err
    for argv, msg in [
        (["nope"], "is not FILE.py:FACTORY"),
        ([f"{tmp_path}/missing.py:make"], "no such file"),
        ([f"{f}:nothing"], "has no 'nothing'"),
        ([f"{f}:make", "--suite", "hard"], "--suite 'hard'"),
    ]:
        assert main([*argv, "--no-progress"]) == 2
        err = capsys.readouterr().err.strip()
        assert "\n" not in err and msg in err, err


def test_shipped_numbers_of_other_episodes_give_no_ceiling_ratio(monkeypatch):
    """The ceiling ratio divides by the shipped ceiling row only when the shipped suite's digest is this one's."""
    import copy
    import importlib

    E = importlib.import_module("hydro_gym.benchmark.evaluate")  # the module (its function has the same name)

    board = leaderboard()
    if not board["rows"]:
        pytest.skip("no shipped leaderboard yet (python -m report writes it)")

    class Zero:
        def predict(self, obs, state=None, episode_start=None, deterministic=True):
            return np.zeros((np.shape(obs)[0], 1), dtype=np.float32), state

    assert evaluate(Zero(), "nominal").suites["nominal"].ceiling_ratio is not None
    other = copy.deepcopy(board)
    other["suites"]["standard"]["nominal"] = "another definition"
    monkeypatch.setattr(E, "leaderboard", lambda: other)
    assert evaluate(Zero(), "nominal").suites["nominal"].ceiling_ratio is None


def test_a_factory_is_built_per_seed_and_an_instance_scored_once():
    built = []

    class P:
        def predict(self, obs, state=None, episode_start=None, deterministic=True):
            return np.zeros((np.shape(obs)[0], 1), dtype=np.float32), state

    def make(cfg, seed):
        built.append(seed)
        return P()

    card = evaluate(make, "nominal", seeds=(0, 1))
    assert built == [0, 1] and card.suites["nominal"].n == 2 and card.suites["nominal"].n_seeds == 2
    with pytest.raises(ValueError, match="unknown suite"):
        evaluate(make, "hard")
    with pytest.raises(TypeError, match="must have predict"):
        evaluate(42, "nominal")


@pytest.mark.slow
def test_a_shipped_row_scored_through_the_cli_gives_the_reports_numbers(tmp_path):
    """The CLI on a shipped name reproduces the leaderboard's quick row (the report's numbers) on every suite."""
    board = leaderboard()
    rows = {r["suite"]: r for r in board["rows"] if r["controller"] == "tuned_pid_robust" and r["variant"] == "quick"}
    if not rows:
        pytest.skip("no shipped leaderboard yet (python -m report writes it)")
    out = tmp_path / "card.json"
    assert main(["tuned_pid_robust", "--suite", "quick", "--out", str(out), "--no-progress"]) == 0
    card = json.loads(out.read_text())
    for name, row in rows.items():
        for k in ("itae", "overshoot_pct", "rms_action_change"):
            mine, theirs = card["suites"][name]["metrics"].get(k), row["metrics"].get(k)
            if theirs is None:
                continue
            assert mine == pytest.approx(theirs, rel=1e-9, abs=1e-12), (name, k)
