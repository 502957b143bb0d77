#!/usr/bin/env bash
# The wheel as a user gets it: build it, install it into a fresh venv outside the checkout, and score a tiny
# controller with the installed CLI from a folder outside the checkout (no baselines/, agents/ or report/ there).
# Usage: bash .ci/wheel_check.sh (from any folder; `python` must have the `build` package: the dev extra).
set -euo pipefail
root="$(cd "$(dirname "$0")/.." && pwd)"
start=$(date +%s)
work="$(mktemp -d)"
trap 'rm -rf "$work"; echo "wheel check: $(( $(date +%s) - start )) s with the clean-up"' EXIT
unset PYTHONPATH  # nothing of the checkout may be importable in the fresh venv

# Build from a copy of what the wheel is made of (the tracked and new files, not the ignored ones), so that a
# stale build/ folder in the checkout cannot put deleted modules into the wheel.
mkdir "$work/src"
(cd "$root" && git ls-files -z --cached --others --exclude-standard -- pyproject.toml README.md LICENSE hydro_gym \
  | tar --null --ignore-failed-read -T - -cf -) | tar -xf - -C "$work/src"
python -m build --wheel --outdir "$work/dist" "$work/src" > "$work/build.log" 2>&1 || { cat "$work/build.log"; exit 1; }
wheel=$(ls "$work"/dist/*.whl)
echo "wheel check: built $(basename "$wheel") ($(( $(date +%s) - start )) s)"

python -m venv "$work/venv"
py="$work/venv/bin/python"
pip_install() { "$py" -m pip install --quiet --no-compile "$@" > "$work/pip.log" 2>&1 || { cat "$work/pip.log"; exit 1; }; }
pip_install torch==2.13.0  # the CPU wheel on local disk; an unpinned torch pulls CUDA
pip_install "$wheel"
echo "wheel check: installed into a fresh venv ($(( $(date +%s) - start )) s)"

mkdir "$work/run"
cd "$work/run"
cat > tiny_ctrl.py <<'EOF'
"""A tiny controller for the wheel check: a proportional law on the scaled speed error."""

import numpy as np


class Proportional:
    def predict(self, obs, state=None, episode_start=None, deterministic=True):
        e = np.asarray(obs, dtype=np.float32)[..., :1]  # column 0: the speed error over 120 rad/s
        return np.clip(2.0 * e, -1.0, 1.0), state

    def reset(self, mask=None):
        pass


def make(cfg):
    return Proportional()
EOF

"$py" - "$work/venv" <<'EOF'
import sys
from importlib import metadata

import hydro_gym

assert hydro_gym.__file__.startswith(sys.argv[1]), f"hydro_gym imported from {hydro_gym.__file__}, not the venv"
assert metadata.version("hydrospeed-gym") == hydro_gym.__version__, "distribution and package versions differ"
from importlib import resources

for data in ("py.typed", "benchmark/leaderboard.json"):
    assert resources.files("hydro_gym").joinpath(data).is_file(), f"{data} is not in the wheel"
EOF

"$py" -m hydro_gym.benchmark tiny_ctrl.py:make --suite quick --out card.json

"$py" - <<'EOF'
import json

from hydro_gym.benchmark import SUITE_NAMES

with open("card.json") as fh:
    card = json.load(fh)
suites = card["suites"]
assert sorted(suites) == sorted(SUITE_NAMES), f"card.json suites {sorted(suites)} != {sorted(SUITE_NAMES)}"
for name, entry in suites.items():
    assert "ceiling_ratio" in entry, f"card.json: suite {name} has no ceiling_ratio"
    assert isinstance(entry.get("metrics"), dict) and "itae" in entry["metrics"], f"card.json: suite {name} metrics"
board = card["leaderboard"]
assert isinstance(board, list), "card.json: leaderboard is not a list"
assert any(r["controller"] == "tiny_ctrl" for r in board), "card.json: the user's row is not on the leaderboard"
print(f"card.json: {len(suites)} suites, {len(board)} leaderboard rows")
EOF
echo "wheel check: passed in $(( $(date +%s) - start )) s"
