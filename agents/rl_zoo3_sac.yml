# rl-zoo3 hyperparameters of the project's SAC agent (agents/pretrained/sac_seed*), rl-zoo3's format.
#
#   python -m rl_zoo3.train --algo sac --env HydroSpeed-v0 --gym-packages hydro_gym \
#       --conf-file agents/rl_zoo3_sac.yml -f logs --seed 0 --eval-freq 10000 --eval-episodes 5
#
# Every value is agents/config.py's V0_CONFIGS["sac"] (see agents/rl_zoo3.yml for the layout of these files).
HydroSpeed-v0:
  n_timesteps: !!float 5e4         # the v0 agents' budget (train.py --timesteps 50000)
  policy: 'MlpPolicy'
  n_envs: 1
  # no normalize: SAC reads the raw observation (already O(1)) and the raw reward
  learning_rate: !!float 3e-4      # constant
  buffer_size: 100000
  learning_starts: 2000
  batch_size: 256
  tau: 0.005
  gamma: 0.99
  train_freq: 1
  gradient_steps: 1
  ent_coef: 'auto'
  policy_kwargs: "dict(net_arch=[64, 64])"
  env_kwargs:
    w_overshoot: 3.0
  env_wrapper:
    - agents.shaping.TimeWeightedError:
        weight: 10.0
        episode_seconds: 2.0

# The HydroSpeed-v1 SAC agents (agents/pretrained/sac_seed*): agents/config.py's SACConfig defaults.
HydroSpeed-v1:
  n_timesteps: !!float 3e6         # train.py DEFAULT_TIMESTEPS["sac"]
  policy: 'MlpPolicy'
  n_envs: 32
  learning_rate: lin_3e-4          # SACConfig.anneal_lr: linear decay to 0
  buffer_size: 1000000
  learning_starts: 10000
  batch_size: 256
  tau: 0.005
  gamma: 0.99
  train_freq: 1
  gradient_steps: 1
  ent_coef: 'auto'
  policy_kwargs: "dict(net_arch=[64, 64])"
  env_wrapper:
    - agents.shaping.TimeWeightedError:
        weight: 10.0
        episode_seconds: 2.0
    - agents.features.PrecisionFeatures:
        spec: {error_scale: 0.5, leak_tau: 0.25, leak_scale: 0.02, dt: 0.005}
