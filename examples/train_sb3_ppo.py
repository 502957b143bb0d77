"""Train stable-baselines3 PPO on HydroSpeed-v1 with SB3's own make_vec_env, then score it on the benchmark.

Run: ``python examples/train_sb3_ppo.py`` (200 k steps, one or two minutes on 2 cores; the shipped PPO trains
6 M steps with ``python train.py``). ``HYDRO_GYM_EXAMPLE_STEPS`` sets the steps, ``HYDRO_GYM_EXAMPLE_SUITE``
the suite (``standard``, or ``quick`` for the first episodes of each suite).
"""

import os

import torch
from stable_baselines3 import PPO
from stable_baselines3.common.env_util import make_vec_env

from hydro_gym.benchmark import evaluate

steps = int(os.environ.get("HYDRO_GYM_EXAMPLE_STEPS", 200_000))
suite = os.environ.get("HYDRO_GYM_EXAMPLE_SUITE", "standard")
torch.set_num_threads(1)  # a 64x64 MLP: one thread is faster than several that wait on each other

# 8 single envs in SB3's DummyVecEnv, each wrapped in a Monitor (episode returns in the log), seeds 0..7.
env = make_vec_env("hydro_gym:HydroSpeed-v1", n_envs=8, seed=0)
model = PPO("MlpPolicy", env, n_steps=256, batch_size=256, gamma=0.99, seed=0, device="cpu", verbose=0)
model.learn(total_timesteps=steps, progress_bar=False)

# An SB3 model answers predict(obs, state, episode_start, deterministic) on a batch: it is a controller as it
# stands. No VecNormalize here, so the raw observations it was trained on are the ones the benchmark gives.
card = evaluate(model, suite=suite, name="ppo_example")
print(card.table())
