"""Training steps/s of RecurrentPPO's LSTM layouts against the history-feature PPO, on 256 native envs.

Run: ``nice -n 10 python perf/bench_recurrent.py`` (about 3 minutes on an idle 2-core machine; ``--steps N``).

Each configuration is the recipe ``train.py`` trains (``agents.config``: the precision features, VecNormalize, the
ITAE-like shaping term), built from its agent spec as ``train.py`` builds it, without evaluation or checkpoints:

* ``rppo-shared``: ``--algo recurrent_ppo`` (the critic reads the actor's LSTM, the default);
* ``rppo-own``: ``--algo recurrent_ppo --hp shared_lstm=false --hp enable_critic_lstm=true`` (the critic's own LSTM);
* ``rppo-nocritic``: ``--algo recurrent_ppo --hp shared_lstm=false`` (a memoryless critic);
* ``ppo-hist8``: ``--hp feature_history=8 --env-kwargs '{"w_overshoot": 40.0}'`` (the shipped history recipe).

Each is timed over ``--steps`` env steps after one warm-up rollout (numba, the first update), one after the other
in this process. The load average is printed before and after: the machine's other processes slow every row
alike, so the ratio to ``ppo-hist8`` is what carries over to another machine (docs/HISTORY.md, "A recurrent policy").
"""

from __future__ import annotations

import argparse
import os
import sys
import time
from typing import Any

sys.path.insert(0, os.path.join(os.path.dirname(os.path.abspath(__file__)), ".."))  # run from a checkout

import torch  # noqa: E402

import hydro_gym  # noqa: E402, F401  (registers the ids)
from agents.config import config_for  # noqa: E402
from agents.factory import make_model  # noqa: E402
from agents.spec import AgentSpec  # noqa: E402

CONFIGS: dict[str, tuple[str, dict[str, Any]]] = {
    "rppo-shared": ("recurrent_ppo", {}),
    "rppo-own": ("recurrent_ppo", {"shared_lstm": False, "enable_critic_lstm": True}),
    "rppo-nocritic": ("recurrent_ppo", {"shared_lstm": False}),
    "ppo-hist8": ("ppo", {"feature_history": 8, "env_kwargs": (("w_overshoot", 40.0),)}),
}


def steps_per_second(algo: str, overrides: dict[str, Any], steps: int, seed: int = 0) -> float:
    """Env steps per second of ``model.learn`` for the config of ``algo`` with ``overrides``."""
    from agents.plan import _features

    cfg = config_for(algo, **overrides)
    task = dict(cfg.env_kwargs)
    spec = AgentSpec(algo, "HydroSpeed-v1", task, _features(cfg, "HydroSpeed-v1", task), None,
                     cfg.normalize_obs, cfg.normalize_reward, cfg.gamma, cfg.itae_weight)  # fmt: skip
    venv = spec.vec_env(cfg.n_envs, seed, "native")
    model = make_model(algo, venv, seed, cfg)
    model.learn(cfg.n_steps * cfg.n_envs)  # warm-up: numba's compilation, the first rollout and update
    t0 = time.perf_counter()
    model.learn(steps, reset_num_timesteps=False)
    elapsed = time.perf_counter() - t0
    venv.close()
    return steps / elapsed


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--steps", type=int, default=655_360, help="env steps timed per configuration (>= 1)")
    parser.add_argument("--only", nargs="*", choices=sorted(CONFIGS), default=None, help="only these rows")
    a = parser.parse_args(argv)
    if a.steps < 1:
        parser.error(f"--steps must be >= 1, got {a.steps}")
    torch.set_num_threads(1)
    print(f"load average before: {os.getloadavg()[0]:.2f}")
    rates = {name: steps_per_second(*CONFIGS[name], a.steps) for name in (a.only or CONFIGS)}
    print(f"load average after: {os.getloadavg()[0]:.2f}")
    ref = rates.get("ppo-hist8")
    for name, rate in rates.items():
        ratio = f"{ref / rate:5.2f}x ppo-hist8's time per step" if ref else ""
        print(f"{name:14s} {rate:9.0f} steps/s  {ratio}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
