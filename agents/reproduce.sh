#!/usr/bin/env bash
# Re-train the shipped agents in agents/pretrained/ exactly as they were produced, then regenerate the report.
#   bash agents/reproduce.sh            # all nine (about 40 CPU-minutes on the 2-core machine)
#   bash agents/reproduce.sh ppo_residual 0   # one residual agent
#   bash agents/reproduce.sh ppo 0      # one agent
# Each run writes agents/pretrained/<algo>_seed<seed>/{model.zip, model.vecnormalize.pkl (PPO), run.json,
# evaluations.npz}; the checkpoints, best_model.* and tb/ are training by-products and are removed (not shipped).
# --vec dummy: the shipped agents were trained on SB3 DummyVecEnvs of single envs, which train.py's default
# (the native batched VecEnv, once hydro_gym.sb3 is installed) would not reproduce bit for bit.
set -euo pipefail
cd "$(dirname "$0")/.."
train_one() {
  local algo=$1 seed=$2 out=agents/pretrained/${1}_seed${2}
  local extra=()
  if [[ $algo == ppo_residual ]]; then
    # PPO correcting the robust-tuned cascade PID: action = clip(a_pid + 0.3 a_agent, -1, 1)
    algo=ppo
    extra=(--residual tuned_pid_robust)
  fi
  rm -rf "$out"
  nice -n 10 python train.py --algo "$algo" --seed "$seed" "${extra[@]}" --out "$out" --vec dummy --no-report --no-progress
  rm -rf "$out/checkpoints" "$out"/best_model.* "$out/tb"
}
if [[ $# -eq 2 ]]; then
  train_one "$1" "$2"
else
  for seed in 0 1 2; do train_one ppo $seed; done
  for seed in 0 1 2; do train_one sac $seed; done
  for seed in 0 1 2; do train_one ppo_residual $seed; done
  nice -n 10 python -m report
fi
