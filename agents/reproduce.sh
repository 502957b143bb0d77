#!/usr/bin/env bash
# Re-train the shipped agents in agents/pretrained/ exactly as they were produced, then regenerate the report.
#   bash agents/reproduce.sh                 # every shipped set: ppo, sac, ppo_residual_trim, seeds 0 1 2 (~3 CPU-hours)
#   bash agents/reproduce.sh ppo 1           # one seed of one set (ppo | sac | ppo_residual_trim)
# Each run writes agents/pretrained/<set>_seed<S>/{model.zip, model.vecnormalize.pkl (PPO), run.json, evaluations.npz};
# the checkpoints, best_model.* and tb/ are training by-products and are removed (not shipped). run.json records
# the budget (total_timesteps, num_timesteps) and the wall time of every session. The earlier agent sets and how to
# reproduce them (at the tag notebook-0.3): docs/HISTORY.md.
#
# ppo and sac: train.py's defaults (the native batched VecEnv, learning rates decayed to 0; agents/config.py). PPO:
# the real drive (HydroSpeedReal-v0 with every condition level drawn per episode, the sensor's up to 1.5x the real
# drive's, plants beyond the box, the action-rate weight 1.0, ramps and sines for 30 % of the set values, the
# overshoot weight 40; agents.config.REAL_DRIVE_TRAINING), 12 M steps on 256 envs, precision features at the noisy
# sensor's zoom with eight steps of history and the set value's rate, an annealed exploration std. SAC:
# the same task and features (the v1 SAC of HydroSpeed-v1 is agents.config.V1_CONFIGS["sac"], docs/HISTORY.md), 3 M
# steps on 32 envs.
# ppo_residual_trim: a PPO correction (scale 0.15) on the adaptive LQI with eight steps of history features and a
# 4x overshoot weight in the training reward; the report runs it inside baselines.trim.StictionTrim (the manifest's
# "trim": true), which is not trained.
set -euo pipefail
cd "$(dirname "$0")/.."
# Budgets: 12 M (PPO) / 3 M (SAC) steps, then, while the last fifth of training still improved the evaluation ITAE by
# 5 % or more (report.run.last_fifth_improvement on evaluations.npz), resumed for 2 M more: each resume re-stretches
# the lr and std schedules to the new total, so the totals are listed.
declare -A EXTEND=([ppo:0]="14000000" [ppo:1]="14000000" [sac:0]="5000000 7000000 9000000" [sac:1]="5000000")
train_one() {
  local kind=$1 seed=$2 args=()
  local out=agents/pretrained/${kind}_seed$seed
  case $kind in
    ppo) ;;
    # the action an increment of the voltage (the residual base hold: agents/README.md, "SAC: the action an increment")
    sac) args=(--algo sac --residual hold --residual-scale 0.1) ;;
    ppo_residual_trim)
      # on HydroSpeed-v1 with the ideal sensors' feature zoom (agents.config.V1_CONFIGS, the recipe it trained with)
      args=(--env-id HydroSpeed-v1 --residual lqi_adaptive --residual-scale 0.15 --hp feature_history=8
            --hp feature_error_scale=0.5 --hp feature_leak_scale=0.02 --hp feature_speed_diff_scale=1.0
            --hp feature_reference_rate_scale=0 --env-kwargs '{"w_overshoot": 40.0}') ;;
    *) echo "reproduce.sh: unknown agent set $kind (ppo | sac | ppo_residual_trim)" >&2; exit 2 ;;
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
else
  for kind in ppo sac ppo_residual_trim; do for seed in 0 1 2; do train_one $kind $seed; done; done
  nice -n 10 python -m report
fi
