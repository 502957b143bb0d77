"""A CleanRL-style single-file loop on the native vector env: augmented random search of a linear policy.

Every iteration evaluates ``2 * num_directions`` perturbed copies of the policy ``a = clip(W obs)`` at once,
one sub-env of ``gymnasium.make_vec("hydro_gym:HydroSpeed-v1", num_envs=...)`` each (one batched kernel call
per step for all of them), and moves ``W`` along the directions that paid (Mania et al. 2018, ARS V1-t).
Then the policy is scored on the benchmark.

Run: ``python examples/cleanrl_vector.py`` (10 M env steps, about a minute on 2 cores); ``--help`` lists
the arguments; ``HYDRO_GYM_EXAMPLE_STEPS`` sets the default of ``--total-steps``, ``HYDRO_GYM_EXAMPLE_SUITE``
that of ``--suite``.
"""

import os
import time
from dataclasses import dataclass

import gymnasium as gym
import numpy as np
import tyro

from hydro_gym.benchmark import evaluate


@dataclass
class Args:
    env_id: str = "hydro_gym:HydroSpeed-v1"
    seed: int = 0
    total_steps: int = int(os.environ.get("HYDRO_GYM_EXAMPLE_STEPS", 10_000_000))
    """env steps over all sub-envs"""
    num_directions: int = 32
    top_directions: int = 16
    """the best directions used in each update"""
    step_size: float = 0.02
    noise: float = 0.03
    suite: str = os.environ.get("HYDRO_GYM_EXAMPLE_SUITE", "standard")


class LinearPolicy:
    """``a = clip(W obs, -1, 1)``: stateless, so it needs no reset."""

    def __init__(self, weights):
        self.weights = np.asarray(weights, dtype=np.float64)

    def predict(self, obs, state=None, episode_start=None, deterministic=True):
        a = np.clip(np.asarray(obs, dtype=np.float64) @ self.weights, -1.0, 1.0)
        return a[..., None].astype(np.float32), state


def returns(envs, weights, seed):
    """The return of one episode of each sub-env, sub-env ``i`` driven by ``weights[i]``.

    Both halves are reset with the same seed, so sub-envs ``i`` and ``i + num_envs / 2`` get the same plant,
    set value and load: a perturbation and its mirror are compared on the same episode.
    """
    first = np.arange(envs.num_envs) < envs.num_envs // 2
    envs.reset(seed=seed, options={"reset_mask": first})
    obs, _ = envs.reset(seed=seed, options={"reset_mask": ~first})
    total = np.zeros(envs.num_envs)
    done = np.zeros(envs.num_envs, dtype=bool)
    while not done.all():  # every sub-env ends at the same step: the episodes are all 2 s long
        action = np.clip(np.einsum("ij,ij->i", obs, weights), -1.0, 1.0)[:, None].astype(np.float32)
        obs, reward, terminated, truncated, _ = envs.step(action)
        total += np.where(done, 0.0, reward)
        done |= terminated | truncated
    return total


if __name__ == "__main__":
    args = tyro.cli(Args)
    rng = np.random.default_rng(args.seed)
    envs = gym.make_vec(args.env_id, num_envs=2 * args.num_directions)  # the native HydroSpeedVectorEnv
    n_obs = envs.single_observation_space.shape[0]
    steps_per_iteration = envs.num_envs * envs.unwrapped.max_episode_steps
    weights = np.zeros(n_obs)
    envs.reset(seed=args.seed)  # the first reset covers every sub-env; later ones reset half each
    start, step, iteration = time.time(), 0, 0
    while step + steps_per_iteration <= args.total_steps:
        delta = rng.standard_normal((args.num_directions, n_obs))
        candidates = np.concatenate([weights + args.noise * delta, weights - args.noise * delta])
        r = returns(envs, candidates, seed=int(rng.integers(2**31)))
        r_plus, r_minus = r[: args.num_directions], r[args.num_directions :]
        best = np.argsort(-np.maximum(r_plus, r_minus))[: args.top_directions]
        sigma = np.concatenate([r_plus[best], r_minus[best]]).std() + 1e-8
        weights = weights + args.step_size / (args.top_directions * sigma) * ((r_plus - r_minus)[best] @ delta[best])
        step += steps_per_iteration
        iteration += 1
        if iteration % 10 == 0:
            print(f"step {step:>9}  mean return {r.mean():8.2f}  SPS {int(step / (time.time() - start))}")
    envs.close()
    print("weights:", np.round(weights, 3))
    print(evaluate(LinearPolicy(weights), suite=args.suite, name="ars_linear").table())
