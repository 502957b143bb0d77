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
import math
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

__all__ = [
    "PPOConfig", "SACConfig", "ALGOS", "V0_CONFIGS", "V1_CONFIGS", "REAL_DRIVE_TRAINING", "SAC_REAL_DRIVE_TRAINING",
    "RANGES", "task_kwargs",
    "config_for", "from_dict", "as_dict", "validate", "steps_per_iteration",
]  # fmt: skip


def _real(v: Any) -> bool:
    return isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v)


def _count(v: Any) -> bool:
    return isinstance(v, int) and not isinstance(v, bool)


def _sac_target_entropy(v: Any) -> bool:
    """SB3's forms: "auto" (-dim(A)) or a finite number (the entropy the temperature holds the policy at)."""
    text = str(v)
    if text == "auto":
        return True
    try:
        return math.isfinite(float(text))
    except ValueError:
        return False


def _sac_ent_coef(v: Any) -> bool:
    """SB3's forms: "auto", "auto_<initial value>" (> 0) or a fixed value (> 0)."""
    text = str(v)
    if text == "auto":
        return True
    try:
        return float(text.removeprefix("auto_")) > 0.0
    except ValueError:
        return False


#: The allowed range of every numeric field (both algorithms), as (check, what the message says). A config
#: outside it is refused when it is built (``__post_init__``), so train.py's ``--hp``, the sweep's ``hp.*``
#: and a recorded config read back all get the same one-line error.
RANGES: dict[str, tuple[Callable[[Any], bool], str]] = {
    "learning_rate": (lambda v: _real(v) and v > 0, "> 0"),
    "n_steps": (lambda v: _count(v) and v >= 1, "an integer >= 1"),
    "n_epochs": (lambda v: _count(v) and v >= 1, "an integer >= 1"),
    "gamma": (lambda v: _real(v) and 0 < v <= 1, "in (0, 1]"),
    "gae_lambda": (lambda v: _real(v) and 0 <= v <= 1, "in [0, 1]"),
    "clip_range": (lambda v: _real(v) and v > 0, "> 0"),
    "vf_coef": (lambda v: _real(v) and v >= 0, ">= 0"),
    "max_grad_norm": (lambda v: _real(v) and v > 0, "> 0"),
    "log_std_init": (lambda v: _real(v), "a finite number"),
    "final_std": (lambda v: _real(v) and v >= 0, ">= 0 (0: a learned std)"),
    "net_arch": (lambda v: all(_count(n) and n >= 1 for n in v), "a list of integers >= 1"),
    "feature_history": (lambda v: _count(v) and v >= 0, "an integer >= 0"),
    "feature_settle_band": (lambda v: _real(v) and v >= 0, ">= 0 (0: off)"),
    "feature_reference_rate_scale": (lambda v: _real(v) and v >= 0, ">= 0 (0: off)"),
    "env_id": (lambda v: isinstance(v, str) and bool(v.strip()), "a Gymnasium id"),
    "feature_error_scale": (lambda v: _real(v) and v > 0, "> 0"),
    "feature_leak_scale": (lambda v: _real(v) and v > 0, "> 0"),
    "feature_speed_diff_scale": (lambda v: _real(v) and v > 0, "> 0"),
    "n_envs": (lambda v: _count(v) and v >= 1, "an integer >= 1"),
    "itae_weight": (lambda v: _real(v) and v >= 0, ">= 0"),
    "buffer_size": (lambda v: _count(v) and v >= 1, "an integer >= 1"),
    "learning_starts": (lambda v: _count(v) and v >= 0, "an integer >= 0"),
    "tau": (lambda v: _real(v) and 0 < v <= 1, "in (0, 1]"),
    "train_freq": (lambda v: _count(v) and v >= 1, "an integer >= 1"),
    "gradient_steps": (lambda v: _count(v) and (v >= 1 or v == -1), "an integer >= 1, or -1 (one per env step)"),
    "sde_sample_freq": (lambda v: _count(v) and (v >= 1 or v == -1), "an integer >= 1, or -1 (every train_freq steps)"),
}
#: Fields whose range depends on the algorithm: PPO normalises advantages over a minibatch (SB3 asserts > 1).
_ALGO_RANGES: dict[str, dict[str, tuple[Callable[[Any], bool], str]]] = {
    "PPOConfig": {
        "batch_size": (lambda v: _count(v) and v >= 2, "an integer >= 2 (PPO normalises advantages over it)"),
        "ent_coef": (lambda v: _real(v) and v >= 0, ">= 0"),
    },
    "SACConfig": {
        "batch_size": (lambda v: _count(v) and v >= 1, "an integer >= 1"),
        "ent_coef": (_sac_ent_coef, '"auto", "auto_<initial value > 0>" or a number > 0'),
        "target_entropy": (_sac_target_entropy, '"auto" or a finite number'),
    },
}


def validate(cfg: Any) -> None:
    """Every field of a config in its range (:data:`RANGES`); raises ``ValueError`` naming the field and the range."""
    rules = {**RANGES, **_ALGO_RANGES.get(type(cfg).__name__, {})}
    for f in dataclasses.fields(cfg):
        value = getattr(cfg, f.name)
        rule = rules.get(f.name)
        if rule is not None and not rule[0](value):
            shown = list(value) if isinstance(value, tuple) else value
            raise ValueError(f"{f.name} must be {rule[1]}, got {shown!r}")


def steps_per_iteration(cfg: PPOConfig | SACConfig, n_envs: int) -> int:
    """Env steps SB3 takes between two checks of the budget: a PPO rollout, SAC's ``train_freq`` steps of every env."""
    per_env = cfg.n_steps if isinstance(cfg, PPOConfig) else cfg.train_freq
    return int(per_env) * n_envs


#: The sensor levels of the training distribution that reach beyond the real drive's: every noise and the speed
#: quantum (:class:`hydro_gym.conditions.Conditions`).
_SENSOR_LEVELS = ("speed_noise", "swash_speed_noise", "angle_noise", "pressure_noise", "current_noise", "speed_quantum")
#: How far beyond the real drive's the sensor levels reach in training: 1.5x, so the ``noisy`` suite's sensor is
#: inside the training range (``randomize`` draws each level times ``U(0, 1)``), not at its edge.
_SENSOR_MARGIN = 1.5


def _real_drive_training(
    sensor_margin: float, w_action_rate: float, moving_reference_prob: float = 0.0, w_overshoot: float | None = None
) -> tuple[tuple[str, Any], ...]:
    from hydro_gym.envs.config import REAL_DRIVE  # the env's own levels, so the two cannot drift apart

    conditions = {**dataclasses.asdict(REAL_DRIVE), "measurement_delay": 1, "randomize": True}
    for name in _SENSOR_LEVELS:
        conditions[name] = conditions[name] * sensor_margin
    extra: tuple[tuple[str, Any], ...] = ()
    if moving_reference_prob:
        extra += (("moving_reference_prob", moving_reference_prob),)
    if w_overshoot is not None:
        extra += (("w_overshoot", w_overshoot),)
    return (
        ("conditions", conditions),
        ("pump_speed_range", (130.0, 270.0)),
        ("bulk_modulus_range", (0.8e9, 6.0e9)),
        ("w_action_rate", w_action_rate),
        *extra,
    )


#: The real drive's training distribution, PPO's task on ``HydroSpeedReal-v0`` (agents/README.md, "The real-drive
#: recipe"): every condition level of :data:`hydro_gym.envs.config.REAL_DRIVE` drawn per episode between 0 and the
#: real drive's (``randomize``), the sensor's noises and quantum up to 1.5x the real drive's (:data:`_SENSOR_MARGIN`),
#: a step of measurement delay besides the actuator's (so the untold delays of the ``delayed`` suite are inside it),
#: plants a fifth of the box's width beyond it on each side (pump 130-270 rad/s, bulk modulus 0.8-6 GPa), and the
#: action-rate weight 1.0 (v1: 0.05): on a noisy sensor the policy otherwise reacts to the noise (rms action change
#: 0.28 on noise-free plants with 0.05). Until issue 26 the levels stopped at the real drive's and the weight was 0.3:
#: on the design plants' ``noisy`` suite that chattered at 0.093-0.106 rms action change, this recipe at 0.041; the
#: weight 3.0 reached 0.029 but overshot 8-13 % on two seeds of three (docs/HISTORY.md, "PPO's chatter on a noisy
#: sensor"). Since issue 26's third session also moving set values (``moving_reference_prob`` 0.3: ramps and sines,
#: which the policy sees through ``PPOConfig.feature_reference_rate_scale``) and the overshoot weight 40 (the real
#: drive's 10): on the design plants the sine's ITAE fell by half and the mean overshoot from 2.5 to 1.0 %
#: (docs/HISTORY.md, "Moving set values and a drawn barrel torque").
REAL_DRIVE_TRAINING: tuple[tuple[str, Any], ...] = _real_drive_training(
    _SENSOR_MARGIN, 1.0, moving_reference_prob=0.3, w_overshoot=40.0
)
#: SAC's real-drive training distribution: :data:`REAL_DRIVE_TRAINING` as it was before issue 26's PPO recipe (the
#: sensor levels up to the real drive's, the action-rate weight 0.3), which the shipped ``sac`` trained on.
SAC_REAL_DRIVE_TRAINING: tuple[tuple[str, Any], ...] = _real_drive_training(1.0, 0.3)


@dataclass(frozen=True)
class PPOConfig:
    """PPO: on-policy, cheap per step, runs several plants in parallel."""

    learning_rate: float = 3e-4
    """Adam step; the SB3/CleanRL continuous-control default, stable with 64x64 nets."""
    anneal_lr: bool = True
    """Decay the step linearly to 0 over the run (CleanRL's default): without it the final policy kept
    jumping between a fast, overshooting law and a slow one from one update to the next (README)."""
    n_steps: int = 64
    """Rollout length per env (0.32 s of plant time): with 256 envs a rollout is 16 384 steps, and the
    envs' episodes are staggered, so each update sees every phase of the transient (v0's agents: 1024 x 4)."""
    batch_size: int = 1024
    """Minibatch size; 256 envs x 64 steps gives 16 minibatches per epoch (v0's agents: 256)."""
    n_epochs: int = 5
    """Passes over each rollout; 5 on 16 384-step rollouts learned faster per second than SB3's 10 (README)."""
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
    final_std: float = 0.01
    """0: the exploration std is learned (SB3; v0's agents). > 0: it is not learned but annealed log-linearly from
    exp(log_std_init) to final_std over the run (``train.StdSchedule``). The learned std settled at 0.04-0.05
    (about 1 V, the width of the swashplate's stick band), so the stochastic training policy had the noise
    dither the plate loose and the deterministic policy, evaluated without it, stuck 0.1-0.2 rad/s off the
    set value; annealing the noise far below the band makes the policy break the stiction itself (README)."""
    net_arch: tuple[int, ...] = (64, 64)
    """Small MLP for both actor and critic; the observation is 9 numbers and the law is smooth."""
    normalize_obs: bool = True
    """VecNormalize the observation (stats saved beside the model as ``vecnormalize.pkl``)."""
    features: bool = True
    """Append the precision features of :mod:`agents.features` (the error zoomed to 0.5 rad/s, a leaky error
    integral) to the policy's observation: in the env's scaling a 0.1 rad/s error is 8e-4 (README)."""
    feature_history: int = 8
    """With ``features``: the steps of history the features also carry (``agents.features.FeatureSpec.history``:
    one-step changes of motor speed and pressure, earlier actions), for identifying the plant and averaging the
    sensor's noise; 0: none (the sac agents, the earlier v1 ppo). On the real drive 8 steps halved the design
    ITAE of the same recipe without them (docs/HISTORY.md, "PPO on the real drive")."""
    feature_history_actions: bool = True
    """With ``feature_history``: the history also carries the earlier actions (``FeatureSpec.history_actions``)."""
    feature_settle_band: float = 0.0
    """With ``features``: the settled-error integral's band [rad/s] (``FeatureSpec.settle_band``; 0: off)."""
    feature_reference_rate_scale: float = 0.5
    """With ``features``: the zoom of the set value's change per step [rad/s] (``FeatureSpec.reference_rate_scale``;
    0: off): the observation carries only this step's set value, so without it a ramp or a sine the policy trains on
    reads as a plant that lags (docs/HISTORY.md, "Moving set values and a drawn barrel torque"). Runs recorded
    before this field: 0."""
    feature_error_scale: float = 3.0
    """With ``features``: the zoom of the error feature ``tanh(e / scale)`` [rad/s] (``FeatureSpec.error_scale``):
    a few times the real drive's speed noise (1.2 rad/s, a 1.23 rad/s quantum); the 0.5 rad/s of the ideal-sensor
    recipes saturates it with noise."""
    feature_leak_scale: float = 0.1
    """With ``features``: the scale of the leaky error integral [rad] (``FeatureSpec.leak_scale``); white noise of
    1.2 rad/s alone moves it by 0.03 rad, more than the ideal recipes' 0.02."""
    feature_speed_diff_scale: float = 3.0
    """With ``feature_history``: the scale of the one-step speed changes [rad/s] (``FeatureSpec.speed_diff_scale``;
    the noise of a difference of two noisy samples is 1.7 rad/s)."""
    normalize_reward: bool = True
    """VecNormalize the reward for training only; the evaluation reward stays raw."""
    n_envs: int = 256
    """Parallel training plants (each its own randomised draw), stepped in one batch by the native VecEnv
    (``hydro_gym.sb3``): 15-25 k steps/s on one core, against about 3 k with v0's 4 DummyVecEnv envs."""
    env_id: str = "HydroSpeedReal-v0"
    """The task of the recipe (``--env-id`` overrides it): the real drive, noisy and quantised sensors, a
    computation delay, a sagging pump."""
    env_kwargs: tuple[tuple[str, Any], ...] = REAL_DRIVE_TRAINING
    """Env keywords on top of the task's own, applied on ``env_id`` only (``--env-kwargs`` overrides them): the
    real drive's training distribution (:data:`REAL_DRIVE_TRAINING`). v0's agents trained on v0 with
    ``w_overshoot=3`` (README)."""
    itae_weight: float = 10.0
    """Weight of the training-only ITAE-like reward term of :mod:`agents.shaping`: the late (settled) speed
    error costs up to 11x the early one. Without it the agents crept up to the set value from below through
    the swashplate's stiction, and their nominal ITAE was 3-5x that with the term (README)."""

    def __post_init__(self) -> None:
        validate(self)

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
    anneal_lr: bool = True
    """Decay the step linearly to 0 over the run, as PPO does (rl-zoo3's ``lin_3e-4``). At a constant step the
    evaluation ITAE of seed 1 kept falling by 8 % per fifth up to 10 M steps (power-law-like, never flat) while
    seeds 0 and 2 sat on a plateau; the decay lets every seed settle within its budget (``agents/README.md``).
    Runs recorded before this field train at a constant step (``from_dict``)."""
    buffer_size: int = 1_000_000
    """Replay capacity; as large as the budget, so nothing is forgotten (v0's agents: 100 000)."""
    learning_starts: int = 10_000
    """Random-action warm-up: 25 episodes of uniform voltages over the 32 envs show the critic the stop and the
    stall (v0's agents: 2 000 on one env)."""
    batch_size: int = 256
    """Replay minibatch (SB3 default)."""
    tau: float = 0.005
    """Polyak rate of the target critics (SB3 default)."""
    gamma: float = 0.99
    """Same horizon reasoning as PPO."""
    n_steps: int = 1
    """n-step returns in the critic's target (SB3's ``NStepReplayBuffer``; 1: SAC's one-step target). One-step
    backups carry a cost back one control period per critic update, slowed further by the target critics' ``tau``;
    n steps carry it n periods. Runs recorded before this field: 1."""
    train_freq: int = 1
    """Gradient steps after every env step (SB3 default)."""
    gradient_steps: int = 1
    """One update per step of the 32 envs (32 transitions): the gradient step is SAC's cost on CPU, and the
    native batch makes the transitions cheap (README)."""
    ent_coef: str = "auto"
    """Learned temperature (SB3's ``"auto"``), holding the policy at ``target_entropy``; a number fixes it."""
    target_entropy: str = "auto"
    """The entropy the learned temperature holds the stochastic policy at: ``"auto"`` is SB3's -dim(A), or a
    number (a string, as SB3's ``ent_coef``). Runs recorded before this field trained with ``"auto"``
    (``from_dict``)."""
    use_sde: bool = False
    """SB3's generalised state-dependent exploration (gSDE): the noise is a function of the state, redrawn every
    ``sde_sample_freq`` steps, instead of white noise every step. Runs recorded before this field: off. A run with
    gSDE does not resume bit for bit: SB3 redraws the exploration matrix as a collection starts, before the
    checkpoint is taken there, so the resumed run draws it again (``agents/README.md``, Training)."""
    sde_sample_freq: int = -1
    """With ``use_sde``: steps between two draws of the exploration matrix; -1: at every collection start, i.e. every
    ``train_freq`` steps (SB3 redraws it there), so with ``train_freq=1`` gSDE's noise is white in time."""
    net_arch: tuple[int, ...] = (64, 64)
    """Small MLPs like PPO, so the two are compared at equal capacity and the zips stay small."""
    features: bool = True
    """The same precision features as PPO (:mod:`agents.features`)."""
    feature_history: int = 8
    """With ``features``: the steps of history the features also carry (``agents.features.FeatureSpec.history``,
    as PPO's), for averaging the sensor's noise and seeing the delays; 0: none (the v1 sac,
    :data:`V1_CONFIGS` ``["sac"]``). Runs recorded before the feature fields: 0 (``from_dict``)."""
    feature_history_actions: bool = True
    """With ``feature_history``: the history also carries the earlier actions (``FeatureSpec.history_actions``)."""
    feature_settle_band: float = 0.0
    """With ``features``: the settled-error integral's band [rad/s] (``FeatureSpec.settle_band``; 0: off)."""
    feature_reference_rate_scale: float = 0.0
    """With ``features``: the zoom of the set value's change per step [rad/s] (``FeatureSpec.reference_rate_scale``;
    0: off)."""
    feature_error_scale: float = 3.0
    """With ``features``: the zoom of the error feature ``tanh(e / scale)`` [rad/s] (``FeatureSpec.error_scale``):
    PPO's noisy-sensor zoom (the v1 sac: 0.5, the ideal sensors')."""
    feature_leak_scale: float = 0.1
    """With ``features``: the scale of the leaky error integral [rad] (``FeatureSpec.leak_scale``; the v1 sac: 0.02)."""
    feature_speed_diff_scale: float = 3.0
    """With ``feature_history``: the scale of the one-step speed changes [rad/s] (``FeatureSpec.speed_diff_scale``;
    the v1 sac: 1.0)."""
    normalize_obs: bool = False
    """The observation is already scaled to O(1) by ``hydro_gym.envs.spec``; moving stats would make replayed
    transitions stale, so SAC reads the raw observation."""
    normalize_reward: bool = False
    """SAC's temperature is tuned against the raw reward scale."""
    n_envs: int = 32
    """32 plants in one native batch, one gradient step per batch step (v0's agents: 1 env)."""
    env_id: str = "HydroSpeedReal-v0"
    """The task of the recipe (``--env-id`` overrides it): the real drive, as PPO's (the v1 sac: HydroSpeed-v1, ideal
    sensors; on the real drive's suites it limit-cycled under the untold delay in every episode)."""
    env_kwargs: tuple[tuple[str, Any], ...] = SAC_REAL_DRIVE_TRAINING
    """Env keywords on top of the task's own, applied on ``env_id`` only: the real drive's training distribution
    (:data:`SAC_REAL_DRIVE_TRAINING`: PPO's before issue 26, the sensors up to the real drive's, the action-rate weight
    0.3; the v1 sac: none)."""
    itae_weight: float = 10.0
    """The same training-only ITAE-like reward term as PPO. For SAC at 50 000 steps it lowered the pump_250
    overshoot (37-44 % against 50-52 % with the env defaults) but not the nominal ITAE (README)."""

    def __post_init__(self) -> None:
        validate(self)

    def sb3_kwargs(self) -> dict[str, Any]:
        """Keyword arguments for :class:`stable_baselines3.SAC`."""
        from stable_baselines3.common.utils import LinearSchedule

        lr = LinearSchedule(self.learning_rate, 0.0, 1.0) if self.anneal_lr else self.learning_rate
        return {
            "learning_rate": lr,
            "buffer_size": self.buffer_size,
            "learning_starts": self.learning_starts,
            "batch_size": self.batch_size,
            "tau": self.tau,
            "gamma": self.gamma,
            "n_steps": self.n_steps,
            "train_freq": self.train_freq,
            "gradient_steps": self.gradient_steps,
            "ent_coef": self.ent_coef,
            "target_entropy": self.target_entropy if self.target_entropy == "auto" else float(self.target_entropy),
            "use_sde": self.use_sde,
            "sde_sample_freq": self.sde_sample_freq,
            "policy_kwargs": {"net_arch": list(self.net_arch)},
        }


ALGOS: dict[str, type[PPOConfig] | type[SACConfig]] = {"ppo": PPOConfig, "sac": SACConfig}

#: The configs of the HydroSpeed-v0 agents (``agents/pretrained/{ppo,sac,ppo_residual}_seed*``, the manifest's
#: ``ppo_v0``, ``sac_v0`` and ``ppo_residual`` sets), which ``agents/rl_zoo3*.yml`` reproduce: 4 (SAC: 1)
#: DummyVecEnv envs of HydroSpeed-v0 with ``w_overshoot=3``, no precision features, a learned std.
V0_CONFIGS: dict[str, PPOConfig | SACConfig] = {
    "ppo": PPOConfig(
        n_steps=1024, batch_size=256, n_epochs=10, n_envs=4, final_std=0.0, features=False,
        env_id="HydroSpeed-v0", env_kwargs=(("w_overshoot", 3.0),), feature_history=0,
    ),
    "sac": SACConfig(
        anneal_lr=False, buffer_size=100_000, learning_starts=2_000, n_envs=1, features=False,
        env_id="HydroSpeed-v0", env_kwargs=(("w_overshoot", 3.0),),
    ),
}  # fmt: skip
#: The configs of the earlier HydroSpeed-v1 agents (ideal sensors, docs/HISTORY.md): the 0.5 release's ``ppo`` set, the
#: residual agents (``ppo_residual_trim``, with ``feature_history=8``) and the first incremental-action ``sac`` set
#: (with ``--residual hold --residual-scale 0.1``), which ``agents/rl_zoo3.yml``'s and ``agents/rl_zoo3_sac.yml``'s
#: HydroSpeed-v1 entries reproduce: the precision features at the ideal sensors' zoom, no history, v1's own reward.
V1_CONFIGS: dict[str, PPOConfig | SACConfig] = {
    "ppo": PPOConfig(
        env_id="HydroSpeed-v1", env_kwargs=(), feature_history=0, feature_error_scale=0.5, feature_leak_scale=0.02,
        feature_speed_diff_scale=1.0, feature_reference_rate_scale=0.0,
    ),
    "sac": SACConfig(
        env_id="HydroSpeed-v1", env_kwargs=(), feature_history=0, feature_error_scale=0.5, feature_leak_scale=0.02,
        feature_speed_diff_scale=1.0,
    ),
}  # fmt: skip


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


def from_dict(algo: str, recorded: dict[str, Any], env_id: str | None = None) -> PPOConfig | SACConfig:
    """The config a run recorded (``run.json`` ``config``), on top of today's defaults for fields it predates.

    A resumed run continues with the settings it started with, even after a default changed. A field the
    record lacks takes the default that held when it was added, ``False`` for on/off switches added later
    (``features``; SAC's ``anneal_lr``) and 0 for ``final_std``, so an old run resumes as it was trained.
    """
    cls = ALGOS[algo.lower()]
    names = {f.name for f in dataclasses.fields(cls)}
    kept = {k: v for k, v in recorded.items() if k in names}
    kept.setdefault("features", False)
    kept.setdefault("feature_reference_rate_scale", 0.0)  # before the field: off
    kept.setdefault("env_id", env_id or cls().env_id)  # a record before the field: the run's own id
    # before the feature fields (PPO's, then SAC's): no history, the ideal sensors' zoom
    for k, v in (("feature_history", 0), ("feature_error_scale", 0.5), ("feature_leak_scale", 0.02),
                 ("feature_speed_diff_scale", 1.0)):  # fmt: skip
        kept.setdefault(k, v)
    if cls is PPOConfig:
        kept.setdefault("final_std", 0.0)
    else:
        kept.setdefault("anneal_lr", False)
        kept.setdefault("target_entropy", "auto")
        kept.setdefault("use_sde", False)
        kept.setdefault("n_steps", 1)
    if "env_kwargs" in kept:
        kept["env_kwargs"] = tuple(dict(kept["env_kwargs"]).items())
    defaults = dataclasses.asdict(cls())
    for k, v in list(kept.items()):
        if isinstance(defaults.get(k), tuple) and isinstance(v, list):
            kept[k] = tuple(v)
    return dataclasses.replace(cls(), **kept)


def task_kwargs(cfg: PPOConfig | SACConfig, env_id: str) -> dict[str, Any]:
    """The recipe's env keywords on ``env_id``: its ``env_kwargs`` on its own ``env_id``, none on another id (the
    real drive's training distribution is not applied to ``--env-id HydroSpeed-v1``)."""
    return dict(cfg.env_kwargs) if env_id.split(":")[-1] == cfg.env_id.split(":")[-1] else {}


def as_dict(cfg: PPOConfig | SACConfig) -> dict[str, Any]:
    """JSON-friendly dict of a config."""
    out = dataclasses.asdict(cfg)
    out["env_kwargs"] = dict(cfg.env_kwargs)
    return {k: (list(v) if isinstance(v, tuple) else v) for k, v in out.items()}
