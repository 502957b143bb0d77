"""Training steps/s of SB3 PPO and SAC: today's DummyVecEnv of 4 single envs against the native VecEnv.

Run: ``nice -n 10 python perf/bench_train.py`` (about 3 minutes; ``--quick`` halves the budgets).

Every configuration runs in this one process, one after the other, and is reported as env-steps
(transitions) per second of ``model.learn`` and as a ratio to the ``dummy-4`` reference:

* ``dummy-4``: the v0 agents' default training env (``agents.config.V0_CONFIGS``),
  ``agents.factory.make_vec_env`` with 4 envs (``DummyVecEnv`` of ``Monitor``-ed single envs, the
  ITAE shaping wrapper, ``VecNormalize``; PPO: ``n_steps=1024, batch_size=256, n_epochs=10``; SAC:
  ``train_freq=1, gradient_steps=1, batch_size=256``);
* ``native-N``: ``VecNormalize(VecMonitor(hydro_gym.sb3.HydroSpeedVecEnv(N)))`` with the same
  env keywords (no ITAE shaping: it is a single-env wrapper today), for N = 16, 64, 256:
  - PPO ``same-work``: ``n_steps = 4096 / N``, ``batch_size=256``, ``n_epochs=10``: the same
    rollout size and the same gradient work per sample as the reference, so the ratio shows
    what the env path alone buys;
  - PPO ``throughput``: ``n_steps=--ppo-n-steps`` (128), 4 minibatches per epoch
    (``batch_size = N n_steps / 4``), ``n_epochs=--ppo-epochs`` (5): fewer, larger
    minibatches, the settings that use 2 cores at 64-256 envs;
  - PPO ``balanced``: ``n_steps=64``, 16 minibatches per epoch (``batch_size = N 64 / 16``),
    ``n_epochs=5``: four times the gradient steps per sample of ``throughput``; at N = 256 these are
    today's PPO defaults (``agents.config.PPOConfig``, without the precision features). In one
    120 s wall-clock training per setting (one seed, a rough indication only; not a shipped
    result) it reached a better evaluation return than ``throughput`` and ``dummy-4`` at 256
    envs: steps/s alone is not learning speed when the gradient steps are what 2 cores lack;
  - SAC: the shipped ``train_freq=1, gradient_steps=1`` (one gradient step per vector step,
    so N transitions per gradient step: the update-to-data ratio is 1/N).

PPO is timed over whole iterations (rollout + update) after the first; SAC over the steps
after ``learning_starts`` (and 20 warm-up steps). The share of PPO time spent collecting
rollouts is printed too. Torch runs ``--torch-threads`` threads (1 by default: the machine's
2 cores are shared). The load average is printed before and after: other processes slow
every row alike, and the ratios are what to compare (the PPO reference is timed first and last,
and the ratios are taken against the mean of the two).
"""

from __future__ import annotations

import argparse
import dataclasses
import os
import platform
import sys
import time
from typing import Any

import numpy as np

sys.path.insert(0, os.path.join(os.path.dirname(os.path.abspath(__file__)), ".."))  # run from a checkout

import stable_baselines3  # noqa: E402
import torch  # noqa: E402
from stable_baselines3.common.callbacks import BaseCallback  # noqa: E402
from stable_baselines3.common.vec_env import VecEnv, VecMonitor, VecNormalize  # noqa: E402

from agents.config import V0_CONFIGS, PPOConfig, SACConfig  # noqa: E402
from agents.factory import make_model, make_vec_env  # noqa: E402
from hydro_gym.sb3 import HydroSpeedVecEnv  # noqa: E402


class Clock(BaseCallback):
    """Wall-clock marks: (time, num_timesteps) at every rollout start and end, every step and the end."""

    def __init__(self) -> None:
        super().__init__()
        self.starts: list[tuple[float, int]] = []
        self.ends: list[float] = []
        self.steps: list[tuple[float, int]] = []
        self.finish: tuple[float, int] = (0.0, 0)

    def _on_rollout_start(self) -> None:
        self.starts.append((time.perf_counter(), self.num_timesteps))

    def _on_rollout_end(self) -> None:
        self.ends.append(time.perf_counter())

    def _on_step(self) -> bool:
        self.steps.append((time.perf_counter(), self.num_timesteps))
        return True

    def _on_training_end(self) -> None:
        self.finish = (time.perf_counter(), self.num_timesteps)


def load() -> str:
    return " ".join(f"{x:.2f}" for x in os.getloadavg())


def native_env(n: int, cfg: PPOConfig | SACConfig, seed: int) -> VecEnv:
    venv: VecEnv = VecMonitor(HydroSpeedVecEnv(n, seed=seed, **dict(cfg.env_kwargs)))
    if cfg.normalize_obs or cfg.normalize_reward:
        venv = VecNormalize(venv, norm_obs=cfg.normalize_obs, norm_reward=cfg.normalize_reward, gamma=cfg.gamma)
    return venv


def dummy_env(n: int, cfg: PPOConfig | SACConfig, seed: int) -> VecEnv:
    return make_vec_env(
        n_envs=n,
        seed=seed,
        env_kwargs=dict(cfg.env_kwargs),
        normalize_obs=cfg.normalize_obs,
        normalize_reward=cfg.normalize_reward,
        gamma=cfg.gamma,
        itae_weight=cfg.itae_weight,
    )


def time_ppo(venv: VecEnv, cfg: PPOConfig, iterations: int, seed: int) -> tuple[float, float]:
    """Env-steps/s over iterations 2..n, and the share of that time spent collecting rollouts."""
    model = make_model("ppo", venv, seed, config=cfg)
    clock = Clock()
    model.learn(iterations * cfg.n_steps * venv.num_envs, callback=clock)
    (t1, n1), (t_end, n_end) = clock.starts[1], clock.finish
    rollout = sum(end - start for (start, _), end in zip(clock.starts[1:], clock.ends[1:], strict=True))
    venv.close()
    return (n_end - n1) / (t_end - t1), rollout / (t_end - t1)


def time_sac(venv: VecEnv, cfg: SACConfig, steps: int, seed: int) -> float:
    """Env-steps/s over ``steps`` vector steps after learning_starts and 20 warm-up steps."""
    model = make_model("sac", venv, seed, config=cfg)
    n = venv.num_envs
    warm = -(-cfg.learning_starts // n) + 20
    clock = Clock()
    model.learn((warm + steps) * n, callback=clock)
    t0, n0 = clock.steps[warm]
    t_end, n_end = clock.finish
    venv.close()
    return (n_end - n0) / (t_end - t0)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="half the budgets")
    parser.add_argument("--envs", type=int, nargs="+", default=[16, 64, 256], help="native env counts")
    parser.add_argument("--ppo-n-steps", type=int, default=128, help="PPO rollout length of the throughput rows")
    parser.add_argument("--ppo-epochs", type=int, default=5, help="PPO epochs of the throughput rows")
    parser.add_argument("--ppo-seconds", type=float, default=12.0, help="rough PPO budget per row [s]")
    parser.add_argument("--sac-steps", type=int, default=300, help="timed SAC vector steps per row")
    parser.add_argument("--torch-threads", type=int, default=1)
    parser.add_argument("--skip", choices=["ppo", "sac"], default=None)
    parser.add_argument("--seed", type=int, default=0)
    args = parser.parse_args()
    scale = 0.5 if args.quick else 1.0
    torch.set_num_threads(args.torch_threads)
    print(
        f"python {platform.python_version()}, SB3 {stable_baselines3.__version__}, torch {torch.__version__} "
        f"({args.torch_threads} thread(s)), numpy {np.__version__}, {os.cpu_count()} cpus"
    )
    print(f"load average at start: {load()}")
    rows: list[tuple[str, str, str, float, Any]] = []

    def report(algo: str, name: str, settings: str, rate: float, extra: Any = None) -> None:
        ref = next((r[3] for r in rows if r[0] == algo and r[1] == "dummy-4"), rate)
        rows.append((algo, name, settings, rate, extra))
        share = f", rollout {extra:.0%} of the time" if extra is not None else ""
        print(f"{algo} {name:<22} {settings:<44} {rate:9.0f} steps/s  x{rate / ref:5.2f}{share}", flush=True)

    if args.skip != "ppo":
        base = V0_CONFIGS["ppo"]  # the reference: the v0 agents' default (4 DummyVecEnv envs)
        # iterations so that each row takes about --ppo-seconds at the speed measured for dummy-4
        ref_rate = 2500.0
        iters = max(2, round(scale * args.ppo_seconds * ref_rate / (base.n_steps * 4)) + 1)
        rate, share = time_ppo(dummy_env(4, base, args.seed), base, iters, args.seed)
        report("PPO", "dummy-4", f"n_steps={base.n_steps} batch={base.batch_size} epochs={base.n_epochs}", rate, share)
        for n in args.envs:
            cfg = dataclasses.replace(base, n_steps=max(1, 4096 // n))
            rate_guess = rate * 1.5
            it = max(2, round(scale * args.ppo_seconds * rate_guess / (cfg.n_steps * n)) + 1)
            r, s = time_ppo(native_env(n, cfg, args.seed), cfg, it, args.seed)
            report("PPO", f"native-{n} same-work", f"n_steps={cfg.n_steps} batch=256 epochs=10", r, s)
        for n in args.envs:
            steps = args.ppo_n_steps
            cfg = dataclasses.replace(base, n_steps=steps, batch_size=n * steps // 4, n_epochs=args.ppo_epochs)
            rate_guess = rate * 5.0
            it = max(2, round(scale * args.ppo_seconds * rate_guess / (steps * n)) + 1)
            r, s = time_ppo(native_env(n, cfg, args.seed), cfg, it, args.seed)
            report(
                "PPO",
                f"native-{n} throughput",
                f"n_steps={steps} batch={cfg.batch_size} epochs={cfg.n_epochs}",
                r,
                s,
            )
        for n in args.envs:
            steps = 64
            cfg = dataclasses.replace(base, n_steps=steps, batch_size=max(64, n * steps // 16), n_epochs=5)
            rate_guess = rate * 4.0
            it = max(2, round(scale * args.ppo_seconds * rate_guess / (steps * n)) + 1)
            r, s = time_ppo(native_env(n, cfg, args.seed), cfg, it, args.seed)
            report(
                "PPO",
                f"native-{n} balanced",
                f"n_steps={steps} batch={cfg.batch_size} epochs={cfg.n_epochs}",
                r,
                s,
            )
        # the load of a shared machine drifts: time the reference again and compare with the mean of both
        again, _ = time_ppo(dummy_env(4, base, args.seed), base, iters, args.seed)
        mean = 0.5 * (rate + again)
        print(f"PPO dummy-4 again: {again:.0f} steps/s; reference = mean {mean:.0f} steps/s; ratios against it:")
        rows[:] = [(a, n, st, r, e) for a, n, st, r, e in rows if a != "PPO" or n != "dummy-4"]
        rows.insert(0, ("PPO", "dummy-4", "", mean, None))
        for a, n, _st, r, _e in rows:
            if a == "PPO" and n != "dummy-4":
                print(f"    PPO {n:<22} x{r / mean:5.2f}")
    if args.skip != "sac":
        sac = V0_CONFIGS["sac"]
        steps = max(20, round(scale * args.sac_steps))
        settings = f"train_freq={sac.train_freq} gradient_steps={sac.gradient_steps} batch={sac.batch_size}"
        report("SAC", "dummy-4", settings + " (UTD 1/4)", time_sac(dummy_env(4, sac, args.seed), sac, steps, args.seed))
        for n in args.envs:
            r = time_sac(native_env(n, sac, args.seed), sac, steps, args.seed)
            report("SAC", f"native-{n}", settings + f" (UTD 1/{n})", r)
    print(f"load average at end: {load()}")
    ppo = {r[1]: r[3] for r in rows if r[0] == "PPO"}
    if "dummy-4" in ppo and len(ppo) > 1:
        best = max((k for k in ppo if k != "dummy-4"), key=ppo.__getitem__)
        verdict = "meets" if ppo[best] >= 5 * ppo["dummy-4"] else "MISSES"
        print(f"target PPO native >= 5x dummy-4: {verdict} (best {best}: x{ppo[best] / ppo['dummy-4']:.1f})")


if __name__ == "__main__":
    main()
