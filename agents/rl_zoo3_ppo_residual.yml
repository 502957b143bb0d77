# rl-zoo3 hyperparameters of the v0 residual PPO agent (ppo_residual in docs/HISTORY.md; seed 0 in tests/fixtures):
# the agent's action is a correction on top of the robust tuned cascade PID,
# action = clip(a_pid + 0.3 a_agent, -1, 1) (agents/residual.py, train.py --residual tuned_pid_robust).
#
#   python -m rl_zoo3.train --algo ppo --env HydroSpeed-v0 --gym-packages hydro_gym \
#       --conf-file agents/rl_zoo3_ppo_residual.yml -f logs --seed 0 --eval-freq 10000 --eval-episodes 5
#
# The PPO values are those of agents/rl_zoo3.yml. The base's gains are pinned to the ones the shipped agents
# were trained with (their run.json), so a later re-tune of baselines/tuned_gains_robust.json changes nothing.
# A zoo run of this file is scored with the same base: report.load_controller(<run folder>) (and
# python -m report --ppo-residual <run folder>) reads the wrapper and its arguments from the run's
# HydroSpeed-v0/config.yml and returns agents.residual.ResidualController(base, policy, 0.3)
# (agents.policy.find_agent); rl_zoo3.enjoy plays it correctly, the wrapper is applied there too.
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
  env_kwargs:
    w_overshoot: 3.0
  env_wrapper:                     # innermost first: the PID base, then the training-only ITAE-like term
    - agents.residual.ResidualActionWrapper:
        base: tuned_pid_robust
        scale: 0.3
        speed_deadband: 0.0            # pinned with the gains: they were tuned without one
        reference_jump_rate: 0.0       # and the prefilter lagged every change of the set value (before 0.9.0)
        gains:
          speed_kp: 1.1378204933511765e-05
          speed_ki: 0.03381161508334991
          speed_kd: 4.663292780200232e-07
          angle_kp: 109.02852967898494
          angle_ki: 2.160854497302065
          angle_kd: 0.006505463304745653
          speed_tf: 0.011591508596753787
          angle_tf: 0.005
          reference_tf: 0.0951979341652796
    - agents.shaping.TimeWeightedError:
        weight: 10.0
        episode_seconds: 2.0
