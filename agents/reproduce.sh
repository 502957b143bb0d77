#!/usr/bin/env bash
# Re-train the shipped agents in agents/pretrained/ exactly as they were produced, then regenerate the report.
#   bash agents/reproduce.sh                 # the HydroSpeed-v1 agents: PPO, PPO with history (2, 8), the residuals on the adaptive LQI, SAC, seeds 0 1 2 (~4 CPU-hours)
#   bash agents/reproduce.sh ppo 1           # one v1 agent (ppo | ppo_hist | ppo_hist8 | ppo_residual_lqi | ppo_residual_fast | sac | sac_const)
#   bash agents/reproduce.sh ppo_v0 0        # one of the earlier HydroSpeed-v0 agents (ppo_v0 | sac_v0 | ppo_residual)
#   bash agents/reproduce.sh v0              # all nine v0 agents (about 40 CPU-minutes)
# Each run writes agents/pretrained/<folder>/{model.zip, model.vecnormalize.pkl (PPO), run.json, evaluations.npz};
# the checkpoints, best_model.* and tb/ are training by-products and are removed (not shipped). run.json records
# the budget (total_timesteps, num_timesteps) and the wall time of every session.
# ppo_residual_trim is not trained: it is the ppo_residual_lqi run folders inside baselines.trim.StictionTrim
# (the manifest's "trim": true), so reproducing ppo_residual_lqi reproduces it.
#
# v1 agents: train.py's defaults (HydroSpeed-v1, the native batched VecEnv, PPO 6 M steps on 256 envs, SAC 3 M
# steps on 32 envs, precision features, PPO's annealed exploration std, learning rates decayed to 0; agents/config.py).
# sac_const: the first v1 SAC agents, trained before SAC's learning rate was decayed (1.5 M steps at a constant step).
# v0 agents: HydroSpeed-v0 with their own settings (agents/config.py V0_CONFIGS), on SB3 DummyVecEnvs of single
# envs, which is how they were trained (the native VecEnv would not reproduce them bit for bit).
set -euo pipefail
cd "$(dirname "$0")/.."
V0_PPO=(--env-id HydroSpeed-v0 --vec dummy --n-envs 4 --timesteps 400000 --eval-freq 10000 --n-eval-episodes 5
        --checkpoint-freq 20000 --env-kwargs '{"w_overshoot": 3.0}'
        --hp n_steps=1024 --hp batch_size=256 --hp n_epochs=10 --hp final_std=0.0 --hp features=false)
V0_SAC=(--algo sac --env-id HydroSpeed-v0 --vec dummy --n-envs 1 --timesteps 50000 --eval-freq 10000
        --n-eval-episodes 5 --checkpoint-freq 20000 --env-kwargs '{"w_overshoot": 3.0}'
        --hp buffer_size=100000 --hp learning_starts=2000 --hp features=false)
# Budgets of the v1 agents: 6 M (PPO) / 3 M (SAC; sac_const 1.5 M) steps, then, while the last fifth of training still
# improved the evaluation ITAE by 5 % or more (report.run.last_fifth_improvement on evaluations.npz), resumed for
# 2 M (sac_const 0.5 M) more: each resume re-stretches the lr and std schedules to the new total, so the totals are
# listed. sac_const seed 1 was stopped at 10 M, still not flat (agents/README.md).
declare -A EXTEND=([ppo:1]="8000000 10000000" [ppo:2]="8000000" [ppo_residual_fast:0]="8000000 10000000" [sac:2]="5000000 7000000 9000000" [sac_const:1]="2000000 2500000 3000000 3500000 4000000 4500000 5000000 5500000 6000000 6500000 7000000 7500000 8000000 8500000 9000000 9500000 10000000")
train_one() {
  local kind=$1 seed=$2 out args=()
  case $kind in
    ppo) out=agents/pretrained/ppo_v1_seed$seed ;;
    sac) out=agents/pretrained/sac_lin_seed$seed; args=(--algo sac) ;;
    sac_const) out=agents/pretrained/sac_v1_seed$seed
      args=(--algo sac --hp anneal_lr=false --timesteps 1500000 --eval-freq 75000 --checkpoint-freq 150000) ;;
    # the v1 PPO recipe with two steps of history features (agents/features.py FeatureSpec.history)
    ppo_hist) out=agents/pretrained/ppo_hist_seed$seed; args=(--hp feature_history=2) ;;
    # eight steps of history and a 4x overshoot weight in the training reward (agents/PILOT2.md)
    ppo_hist8) out=agents/pretrained/ppo_hist8_seed$seed; args=(--hp feature_history=8 --env-kwargs '{"w_overshoot": 40.0}') ;;
    # the ppo_hist8 recipe as a correction (scale 0.15) on the adaptive LQI (agents/PILOT3.md)
    ppo_residual_lqi) out=agents/pretrained/ppo_residual_lqi_seed$seed
      args=(--residual lqi_adaptive --residual-scale 0.15 --hp feature_history=8 --env-kwargs '{"w_overshoot": 40.0}') ;;
    # the same correction on the LQI with the faster (40 ms) set-value prefilter (agents/PILOT4.md)
    ppo_residual_fast) out=agents/pretrained/ppo_residual_fast_seed$seed
      args=(--residual lqi_adaptive_fast --residual-scale 0.15 --hp feature_history=8 --env-kwargs '{"w_overshoot": 40.0}') ;;
    ppo_v0) out=agents/pretrained/ppo_seed$seed; args=("${V0_PPO[@]}") ;;
    sac_v0) out=agents/pretrained/sac_seed$seed; args=("${V0_SAC[@]}") ;;
    # PPO correcting the robust-tuned cascade PID: action = clip(a_pid + 0.3 a_agent, -1, 1)
    ppo_residual) out=agents/pretrained/ppo_residual_seed$seed; args=("${V0_PPO[@]}" --residual tuned_pid_robust) ;;
    *) echo "reproduce.sh: unknown agent $kind (ppo | ppo_hist | ppo_hist8 | ppo_residual_lqi | ppo_residual_fast | sac | sac_const | ppo_v0 | sac_v0 | ppo_residual)" >&2; exit 2 ;;
  esac
  rm -rf "$out"
  nice -n 10 python train.py --seed "$seed" "${args[@]}" --out "$out" --no-report --no-progress
  for total in ${EXTEND[$kind:$seed]:-}; do
    nice -n 10 python train.py --out "$out" --resume --timesteps "$total" --no-report --no-progress
  done
  rm -rf "$out/checkpoints" "$out"/best_model.* "$out/tb"
}
if [[ $# -eq 2 ]]; then
  train_one "$1" "$2"
elif [[ $# -eq 1 && $1 == v0 ]]; then
  for kind in ppo_v0 sac_v0 ppo_residual; do for seed in 0 1 2; do train_one $kind $seed; done; done
  nice -n 10 python -m report
else
  for kind in ppo ppo_hist ppo_hist8 ppo_residual_lqi ppo_residual_fast sac sac_const; do for seed in 0 1 2; do train_one $kind $seed; done; done
  nice -n 10 python -m report
fi
