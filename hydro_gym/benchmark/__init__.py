"""The HydroSpeed benchmark: fixed, seeded suites, one scorer, and a scorecard against the ceiling.

    from hydro_gym.benchmark import evaluate
    card = evaluate(my_controller, suite="quick")     # or "standard", a suite name, or a list of names
    print(card.table())                               # per suite: ITAE, overshoot, rms action change, x ceiling
    card.to_dict()                                    # {"suites": {name: {"metrics", "ceiling_ratio", ...}}, ...}

From the shell: ``python -m hydro_gym.benchmark my_ctrl.py:make --suite quick --out card.json``.
"""

from hydro_gym.benchmark.evaluate import VARIANTS, Scorecard, SuiteScore, evaluate, leaderboard, suite_set
from hydro_gym.benchmark.scoring import aggregate, run_suite, score, score_suite
from hydro_gym.benchmark.suites import QUICK_EPISODES, SUITE_NAMES, Suite, build_suites, grid_suite

__all__ = [
    "VARIANTS",
    "QUICK_EPISODES",
    "SUITE_NAMES",
    "Scorecard",
    "SuiteScore",
    "Suite",
    "aggregate",
    "build_suites",
    "evaluate",
    "grid_suite",
    "leaderboard",
    "run_suite",
    "score",
    "score_suite",
    "suite_set",
]
