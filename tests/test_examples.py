"""examples/ run as a user runs them, on a tiny budget: each trains (if it does) and prints its scorecard."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import pytest

from hydro_gym.benchmark import QUICK_EPISODES, SUITE_NAMES

ROOT = Path(__file__).resolve().parents[1]
EXAMPLES = ROOT / "examples"
# the budget each example is run on here: training steps (HYDRO_GYM_EXAMPLE_STEPS) and the quick suites
BUDGETS = {
    "score_pi.py": ("pi", None),
    "train_sb3_ppo.py": ("ppo_example", 2048),
    "cleanrl_vector.py": ("ars_linear", 2 * 32 * 400 * 2),  # two iterations of 32 mirrored pairs, 400 steps
}


def test_every_example_is_run_here():
    assert sorted(p.name for p in EXAMPLES.glob("*.py")) == sorted(BUDGETS)


@pytest.mark.slow
@pytest.mark.parametrize("name", sorted(BUDGETS))
def test_an_example_runs_and_prints_its_scorecard(name, tmp_path):
    label, steps = BUDGETS[name]
    env = {**os.environ, "PYTHONPATH": str(ROOT), "HYDRO_GYM_EXAMPLE_SUITE": "quick"}
    if steps is not None:
        env["HYDRO_GYM_EXAMPLE_STEPS"] = str(steps)
    done = subprocess.run(
        [sys.executable, str(EXAMPLES / name)], cwd=tmp_path, env=env, capture_output=True, text=True, timeout=300
    )
    assert done.returncode == 0, done.stderr[-2000:]
    lines = done.stdout.splitlines()
    assert f"{label} (quick)" in lines, done.stdout[-2000:]
    # one line per suite with its episode count: the quick variant's first episodes of each suite
    rows = {line.split()[0]: line.split() for line in lines if line.split() and line.split()[0] in SUITE_NAMES}
    assert sorted(rows) == sorted(SUITE_NAMES), done.stdout[-2000:]
    assert all(int(r[1]) <= QUICK_EPISODES for r in rows.values()), "the example ignored HYDRO_GYM_EXAMPLE_SUITE=quick"
    assert not list(tmp_path.iterdir()), "an example left files in the working folder"
