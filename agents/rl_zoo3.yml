# rl-zoo3 hyperparameters of the project's PPO agents, rl-zoo3's format.
#
#   pip install -e ".[zoo]"
#   python -m rl_zoo3.train --algo ppo --env HydroSpeed-v0 --gym-packages hydro_gym \
#       --conf-file agents/rl_zoo3.yml -f logs --seed 0 --eval-freq 10000 --eval-episodes 5
#
# Three entries: HydroSpeed-v0 (the earlier v0 agents, ppo_v0 in docs/HISTORY.md), HydroSpeed-v1 (the earlier v1
# agents) and HydroSpeedReal-v0 (the shipped agents: ppo, agents/pretrained/ppo_seed*); pass --env for the latter two.
# Run from the repository root: env_wrapper names agents.shaping, which is not part of the installed package.
# rl-zoo3 keys a file by env id only, so each algorithm has its own file, as in rl-zoo3's hyperparams/<algo>.yml:
#   agents/rl_zoo3.yml              --algo ppo   (this file)
#   agents/rl_zoo3_sac.yml          --algo sac   (agents/pretrained/sac_seed*)
#   agents/rl_zoo3_ppo_residual.yml --algo ppo   (the v0 residual PPO, ppo_residual in docs/HISTORY.md)
# Every value is agents/config.py's V0_CONFIGS["ppo"] (the HydroSpeed-v0 agents, the manifest's ppo_v0 set; the v1
# agents' recipe needs train.py: see agents/README.md); tests/test_zoo.py fails when the two drift apart.
HydroSpeed-v0:
  n_timesteps: !!float 4e5         # the v0 agents' budget (train.py --timesteps 400000)
  policy: 'MlpPolicy'
  n_envs: 4                        # DummyVecEnv of 4 randomised plants (rl-zoo3 seeds env i with seed + i)
  normalize: true                  # VecNormalize obs and reward, gamma taken from below; stats saved as
                                   # <run>/HydroSpeed-v0/vecnormalize.pkl
  learning_rate: lin_3e-4          # PPOConfig.anneal_lr: 3e-4 decayed linearly to 0
  n_steps: 1024
  batch_size: 256
  n_epochs: 10
  gamma: 0.99
  gae_lambda: 0.95
  clip_range: 0.2
  ent_coef: 0.0
  vf_coef: 0.5
  max_grad_norm: 0.5
  policy_kwargs: "dict(log_std_init=-0.5, net_arch=dict(pi=[64, 64], vf=[64, 64]))"
  env_kwargs:                      # the training task's reward weights; --env-kwargs replaces the whole dict
    w_overshoot: 3.0
  env_wrapper:                     # PPOConfig.itae_weight: the training-only ITAE-like reward term
    - agents.shaping.TimeWeightedError:
        weight: 10.0
        episode_seconds: 2.0

# The earlier HydroSpeed-v1 PPO agents (ideal sensors; the 0.5 release's ppo set, docs/HISTORY.md): agents/config.py's
# V1_CONFIGS["ppo"] (tests/test_zoo.py checks them). rl-zoo3 steps the 256 envs as a DummyVecEnv of single envs
# (about 3 k steps/s here, so the 6 M steps take about half an hour; train.py's native batch takes 4-7 minutes) and
# resumes differently from train.py, so a zoo run is the same recipe, not the same weights.
HydroSpeed-v1:
  n_timesteps: !!float 6e6         # the v1 agents' budget (train.py's default until 0.8.0)
  policy: 'MlpPolicy'
  n_envs: 256
  normalize: true
  learning_rate: lin_3e-4
  n_steps: 64
  batch_size: 1024
  n_epochs: 5
  gamma: 0.99
  gae_lambda: 0.95
  clip_range: 0.2
  ent_coef: 0.0
  vf_coef: 0.5
  max_grad_norm: 0.5
  policy_kwargs: "dict(log_std_init=-0.5, net_arch=dict(pi=[64, 64], vf=[64, 64]))"
  env_wrapper:                     # the ITAE-like term, then the precision features (agents/features.py)
    - agents.shaping.TimeWeightedError:
        weight: 10.0
        episode_seconds: 2.0
    - agents.features.PrecisionFeatures:
        spec: {error_scale: 0.5, leak_tau: 0.25, leak_scale: 0.02, dt: 0.005}
  callback:                        # PPOConfig.final_std: the exploration std annealed from exp(-0.5) to 0.01
    - agents.schedules.StdSchedule:
        std0: 0.6065306597126334
        std1: 0.01
        total: 6000000

# The shipped PPO agents on the real drive (agents/pretrained/ppo_seed*, the manifest's ppo set): agents/config.py's
# PPOConfig defaults (tests/test_zoo.py checks them), its env_kwargs the real drive's training distribution
# (agents.config.REAL_DRIVE_TRAINING) and its features eight steps of history at the noisy sensor's zoom and the set
# value's rate.
HydroSpeedReal-v0:
  n_timesteps: !!float 12e6        # train.py DEFAULT_TIMESTEPS["ppo"]
  policy: 'MlpPolicy'
  n_envs: 256
  normalize: true
  learning_rate: lin_3e-4
  n_steps: 64
  batch_size: 1024
  n_epochs: 5
  gamma: 0.99
  gae_lambda: 0.95
  clip_range: 0.2
  ent_coef: 0.0
  vf_coef: 0.5
  max_grad_norm: 0.5
  policy_kwargs: "dict(log_std_init=-0.5, net_arch=dict(pi=[64, 64], vf=[64, 64]))"
  env_kwargs:                      # every level drawn per episode up to the real drive's (the sensor's up to 1.5x
                                   # it), plants beyond the box, ramps and sines, the overshoot weight 40
    conditions: {speed_noise: 1.7999999999999998, swash_speed_noise: 0.15000000000000002,
                 angle_noise: 0.003926990816987241, pressure_noise: 75000.0, current_noise: 0.045,
                 speed_quantum: 1.8407769454627694,
                 measurement_delay: 1, actuator_delay: 1, pump_sag: 0.01, pump_walk: 2.0, pump_walk_bound: 5.0,
                 randomize: true}
    pump_speed_range: [130.0, 270.0]
    bulk_modulus_range: [800000000.0, 6000000000.0]
    w_action_rate: 1.0
    moving_reference_prob: 0.3
    w_overshoot: 40.0
  env_wrapper:
    - agents.shaping.TimeWeightedError:
        weight: 10.0
        episode_seconds: 2.0
    - agents.features.PrecisionFeatures:
        spec: {error_scale: 3.0, leak_tau: 0.25, leak_scale: 0.1, dt: 0.005, history: 8, speed_diff_scale: 3.0,
               pressure_diff_scale: 200000.0, history_actions: true, reference_rate_scale: 0.5}
  callback:
    - agents.schedules.StdSchedule:
        std0: 0.6065306597126334
        std1: 0.01
        total: 12000000
