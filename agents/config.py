"""Hyperparameters of the SB3 agents, one readable dataclass per algorithm.

Each field says why it has its value; the measured evidence (which alternatives were tried,
with the command and the number) is in ``agents/README.md``, section "Hyperparameters".

Time scales that drive the choices: the control period is 5 ms and an episode is 2 s
(400 steps). The speed loop settles in roughly 0.2-0.5 s, so a discount of 0.99 (an
effective horizon of ~100 steps = 0.5 s) sees the whole transient without making the
value target noisy over the 2 s episode.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from typing import Any

__all__ = ["PPOConfig", "SACConfig", "ALGOS", "config_for", "as_dict"]


@dataclass(frozen=True)
class PPOConfig:
    """PPO: on-policy, cheap per step, runs several plants in parallel."""

    learning_rate: float = 3e-4
    """Adam step; the SB3/CleanRL continuous-control default, stable with 64x64 nets."""
    anneal_lr: bool = True
    """Decay the step linearly to 0 over the run (CleanRL's default): without it the final policy kept
    jumping between a fast, overshooting law and a slow one from one update to the next (README)."""
    n_steps: int = 1024
    """Rollout length per env (5.1 s of plant time = 2.5 episodes), so every update sees whole transients."""
    batch_size: int = 256
    """Minibatch size; 4 envs x 1024 steps gives 16 minibatches per epoch."""
    n_epochs: int = 10
    """Passes over each rollout (SB3 default)."""
    gamma: float = 0.99
    """Discount: ~100-step (0.5 s) horizon, the settling time of the speed loop."""
    gae_lambda: float = 0.95
    """GAE bias/variance trade-off (SB3 default)."""
    clip_range: float = 0.2
    """PPO clip (SB3 default)."""
    ent_coef: float = 0.0
    """No entropy bonus: the state-independent log-std already explores; a bonus keeps the voltage noisy."""
    vf_coef: float = 0.5
    """Value loss weight (SB3 default)."""
    max_grad_norm: float = 0.5
    """Gradient clipping (SB3 default)."""
    log_std_init: float = -0.5
    """Initial exploration std exp(-0.5) = 0.6 of full voltage: wide enough to find the stop, not bang-bang."""
    final_std: float = 0.0
    """0: the exploration std is learned (SB3). > 0: it is not learned but annealed log-linearly from
    exp(log_std_init) to final_std over the run (``train.StdSchedule``). The learned std settled at 0.04-0.05
    (about 1 V, the width of the swashplate's stick band), so the stochastic training policy had the noise
    dither the plate loose and the deterministic policy, evaluated without it, stuck 0.1-0.2 rad/s off the
    set value; annealing the noise far below the band makes the policy break the stiction itself (README)."""
    net_arch: tuple[int, ...] = (64, 64)
    """Small MLP for both actor and critic; the observation is 9 numbers and the law is smooth."""
    normalize_obs: bool = True
    """VecNormalize the observation (stats saved beside the model as ``vecnormalize.pkl``)."""
    normalize_reward: bool = True
    """VecNormalize the reward for training only; the evaluation reward stays raw."""
    n_envs: int = 4
    """Parallel training plants (each its own randomised draw)."""
    env_kwargs: tuple[tuple[str, Any], ...] = (("w_overshoot", 3.0),)
    """Env keywords of the training task (the reward weights); ``--env-kwargs`` overrides them. Overshoot
    costs 4x the plain error (env default 2x): with 2x the agent overshot 8-67 % across the scenarios,
    with 11x (w_overshoot=10) it stopped short of the reference (README, "Hyperparameters")."""
    itae_weight: float = 10.0
    """Weight of the training-only ITAE-like reward term of :mod:`agents.shaping`: the late (settled) speed
    error costs up to 11x the early one. Without it the agents crept up to the set value from below through
    the swashplate's stiction, and their nominal ITAE was 3-5x that with the term (README)."""

    def sb3_kwargs(self) -> dict[str, Any]:
        """Keyword arguments for :class:`stable_baselines3.PPO`."""
        from stable_baselines3.common.utils import LinearSchedule

        lr = LinearSchedule(self.learning_rate, 0.0, 1.0) if self.anneal_lr else self.learning_rate
        return {
            "learning_rate": lr,
            "n_steps": self.n_steps,
            "batch_size": self.batch_size,
            "n_epochs": self.n_epochs,
            "gamma": self.gamma,
            "gae_lambda": self.gae_lambda,
            "clip_range": self.clip_range,
            "ent_coef": self.ent_coef,
            "vf_coef": self.vf_coef,
            "max_grad_norm": self.max_grad_norm,
            "policy_kwargs": {
                "net_arch": {"pi": list(self.net_arch), "vf": list(self.net_arch)},
                "log_std_init": self.log_std_init,
            },
        }


@dataclass(frozen=True)
class SACConfig:
    """SAC: off-policy, sample-efficient, one gradient step per env step (slow per step on CPU)."""

    learning_rate: float = 3e-4
    """Adam step for actor, critics and temperature (SB3 default)."""
    buffer_size: int = 100_000
    """Replay capacity; larger than any budget we train for, so nothing is forgotten."""
    learning_starts: int = 2_000
    """Random-action warm-up: 5 episodes of uniform voltages show the critic the stop and the stall."""
    batch_size: int = 256
    """Replay minibatch (SB3 default)."""
    tau: float = 0.005
    """Polyak rate of the target critics (SB3 default)."""
    gamma: float = 0.99
    """Same horizon reasoning as PPO."""
    train_freq: int = 1
    """Gradient steps after every env step (SB3 default)."""
    gradient_steps: int = 1
    """One update per env step (SB3 default); 2 doubles the CPU cost for little gain at this budget."""
    ent_coef: str = "auto"
    """Learned temperature, target entropy -1 (one action dimension)."""
    net_arch: tuple[int, ...] = (64, 64)
    """Small MLPs like PPO, so the two are compared at equal capacity and the zips stay small."""
    normalize_obs: bool = False
    """The observation is already scaled to O(1) by ``hydro_gym.envs.spec``; moving stats would make replayed
    transitions stale, so SAC reads the raw observation."""
    normalize_reward: bool = False
    """SAC's temperature is tuned against the raw reward scale."""
    n_envs: int = 1
    """One env: SAC's cost is the gradient step, not the simulation."""
    env_kwargs: tuple[tuple[str, Any], ...] = (("w_overshoot", 3.0),)
    """Env keywords of the training task: the same reward weights as PPO, so the two solve the same task."""
    itae_weight: float = 10.0
    """The same training-only ITAE-like reward term as PPO. For SAC at 50 000 steps it lowered the pump_250
    overshoot (37-44 % against 50-52 % with the env defaults) but not the nominal ITAE (README)."""

    def sb3_kwargs(self) -> dict[str, Any]:
        """Keyword arguments for :class:`stable_baselines3.SAC`."""
        return {
            "learning_rate": self.learning_rate,
            "buffer_size": self.buffer_size,
            "learning_starts": self.learning_starts,
            "batch_size": self.batch_size,
            "tau": self.tau,
            "gamma": self.gamma,
            "train_freq": self.train_freq,
            "gradient_steps": self.gradient_steps,
            "ent_coef": self.ent_coef,
            "policy_kwargs": {"net_arch": list(self.net_arch)},
        }


ALGOS: dict[str, type[PPOConfig] | type[SACConfig]] = {"ppo": PPOConfig, "sac": SACConfig}


def config_for(algo: str, **overrides: Any) -> PPOConfig | SACConfig:
    """The default config of ``algo`` ("ppo" or "sac") with ``overrides`` applied."""
    try:
        cls = ALGOS[algo.lower()]
    except KeyError:
        raise ValueError(f"unknown algorithm {algo!r}; choose one of {sorted(ALGOS)}") from None
    cfg = cls()
    names = {f.name for f in dataclasses.fields(cfg)}
    bad = set(overrides) - names
    if bad:
        raise ValueError(f"{cls.__name__} has no field(s) {sorted(bad)}")
    return dataclasses.replace(cfg, **overrides)


def as_dict(cfg: PPOConfig | SACConfig) -> dict[str, Any]:
    """JSON-friendly dict of a config."""
    out = dataclasses.asdict(cfg)
    out["env_kwargs"] = dict(cfg.env_kwargs)
    return {k: (list(v) if isinstance(v, tuple) else v) for k, v in out.items()}
