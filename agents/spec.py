"""The agent record: one frozen spec of what an agent is, written once beside the model at training.

``<run>/agent.json`` holds the algorithm, the env id, the task keywords the agent trained on, the precision
features, the residual base and the observation/reward normalisation. It is the only input to building

* the training env and the evaluation env (:meth:`AgentSpec.vec_env`: SB3 VecEnv, gym wrappers or the
  batched native VecEnv with the same transforms),
* the single gym env, as rl-zoo3 and the loader build it (:meth:`AgentSpec.env_fn`),
* the controller around a loaded policy (:meth:`AgentSpec.controller`: features, then the residual base),

so training, evaluation and loading cannot disagree on what the agent sees and does. ``train.py`` writes it when
a run starts and a resumed run reads it back. Folders written before the record existed (the shipped agents,
rl-zoo3 runs) are read from the same fields of their ``run.json`` (:meth:`AgentSpec.from_run`) or of their
rl-zoo3 ``config.yml`` (``agents.policy.find_agent``); ``python -m agents.convert --spec FOLDER...`` writes the record
into such a folder once, checking that the folder then loads with bit-identical actions.
"""

from __future__ import annotations

import json
import math
from collections.abc import Callable, Mapping
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

from agents.factory import HYDRO_ENV_ID, make_env_fn, make_vec_env, wrap_env
from agents.features import FeatureController, FeatureSpec, n_features
from agents.residual import ResidualController, make_base, wrapper_kwargs
from hydro_gym.envs.spec import OBS_SIZE

__all__ = ["FORMAT", "SPEC_NAME", "ZOO_WRAPPER", "AgentSpec", "find_spec", "write_spec", "zoo_wrapper"]

FORMAT = "hydro_gym.agent-spec/1"
#: The file name of the record, in the run folder beside ``model.zip``.
SPEC_NAME = "agent.json"
#: The rl-zoo3 ``env_wrapper`` that applies a spec (:func:`zoo_wrapper`), as a config names it.
ZOO_WRAPPER = "agents.spec.zoo_wrapper"


@dataclass(frozen=True)
class AgentSpec:
    """What an agent is, independent of its weights.

    Attributes:
        algo: "ppo" | "sac".
        env_id: the Gymnasium id it trained on (``HydroSpeed-v1``, ``HydroSpeed-v0``, ...).
        task: the env keyword arguments it trained with (the config's ``env_kwargs`` and ``--env-kwargs``).
        features: the precision features' settings (:class:`agents.features.FeatureSpec`), or None.
        residual: the residual base (``base``, ``scale``, recorded ``gains``, ``friction_compensation``,
            ``speed_deadband``, ``reference_jump_rate``, ``task``; :func:`agents.residual.wrapper_kwargs`), or
            None.
        normalize_obs: observations normalised by VecNormalize statistics saved beside the model.
        normalize_reward: rewards normalised in training (training only).
        gamma: the discount of the reward normalisation (training only).
        itae_weight: the ITAE-like reward term of :mod:`agents.shaping` (training only; 0: off).
    """

    algo: str
    env_id: str = HYDRO_ENV_ID
    task: Mapping[str, Any] = field(default_factory=dict)
    features: Mapping[str, Any] | None = None
    residual: Mapping[str, Any] | None = None
    normalize_obs: bool = False
    normalize_reward: bool = False
    gamma: float = 0.99
    itae_weight: float = 0.0

    def __post_init__(self) -> None:
        """Check the fields (each error names the field)."""
        if self.algo not in ("ppo", "sac"):
            raise ValueError(f"agent spec: algo must be 'ppo' or 'sac', got {self.algo!r}")
        if not isinstance(self.env_id, str) or not self.env_id:
            raise ValueError(f"agent spec: env_id must be a Gymnasium id, got {self.env_id!r}")
        if not isinstance(self.task, Mapping):
            raise ValueError(f"agent spec: task must be a mapping of env keywords, got {self.task!r}")
        if self.features is not None:
            FeatureSpec.from_dict(dict(self.features))  # its own one-line error
        if self.residual is not None:
            wrapper_kwargs(dict(self.residual))
        if not (math.isfinite(self.gamma) and 0.0 < self.gamma <= 1.0):
            raise ValueError(f"agent spec: gamma must be in (0, 1], got {self.gamma!r}")
        if not (math.isfinite(self.itae_weight) and self.itae_weight >= 0.0):
            raise ValueError(f"agent spec: itae_weight must be >= 0, got {self.itae_weight!r}")

    # ------------------------------------------------------------------ what it is
    @property
    def label(self) -> str:
        """What the agent is: ``ppo``, ``sac``, ``ppo_residual``, ..."""
        return f"{self.algo}_residual" if self.residual else self.algo

    @property
    def observation_size(self) -> int:
        """The policy's observation size: the env's observation and the precision features."""
        return OBS_SIZE + n_features(dict(self.features) if self.features else None)

    # ------------------------------------------------------------------ the three forms
    def env_fn(self, monitor: bool = False, shaping: bool = False) -> Callable[[], Any]:
        """A thunk building one env as the agent sees it (residual base, features; with ``shaping`` the
        training-only reward term too)."""
        return make_env_fn(
            self.env_id,
            dict(self.task),
            monitor=monitor,
            residual=self._residual(),
            itae_weight=self.itae_weight if shaping else 0.0,
            features=self._features(),
        )

    def wrap(self, env: Any, shaping: bool = False) -> Any:
        """The agent's wrappers around an env made elsewhere (rl-zoo3's): :func:`agents.factory.wrap_env`."""
        return wrap_env(env, self._residual(), self.itae_weight if shaping else 0.0, self._features())

    def vec_env(self, n_envs: int, seed: int, vec: str, training: bool = True) -> Any:
        """The training VecEnv (``training``) or the evaluation VecEnv (same wrapper stack, frozen statistics,
        raw rewards): env ``i`` seeded ``seed + i`` (:func:`agents.factory.make_vec_env`)."""
        return make_vec_env(
            self.env_id,
            n_envs,
            seed,
            env_kwargs=dict(self.task),
            normalize_obs=self.normalize_obs,
            normalize_reward=self.normalize_reward if training else False,
            gamma=self.gamma,
            training=training,
            residual=self._residual(),
            itae_weight=self.itae_weight,
            vec=vec,
            features=self._features(),
        )

    def controller(self, policy: Any, name: str) -> Any:
        """The agent as a controller: ``policy`` (the loaded policy on the features' observation) inside the
        features' transform, inside the residual composition with its base."""
        ctrl = policy
        if self.features:
            ctrl = FeatureController(ctrl, FeatureSpec.from_dict(dict(self.features)), name=name)
        if self.residual:
            res = wrapper_kwargs(dict(self.residual))
            base = make_base(
                res["base"],
                res["gains"],
                res["friction_compensation"],
                res["task"],
                speed_deadband=res["speed_deadband"],
                reference_jump_rate=res["reference_jump_rate"],
            )
            ctrl = ResidualController(base, ctrl, res["scale"], name=name)
        return ctrl

    def _residual(self) -> dict[str, Any] | None:
        return dict(self.residual) if self.residual else None

    def _features(self) -> dict[str, Any] | None:
        return dict(self.features) if self.features else None

    # ------------------------------------------------------------------ the record
    def to_dict(self) -> dict[str, Any]:
        """The record as JSON data (``format`` first)."""
        d = asdict(self)
        d["task"] = dict(self.task)
        return {"format": FORMAT, **d}

    @classmethod
    def from_dict(cls, d: Mapping[str, Any], source: str = "agent spec") -> AgentSpec:
        """A spec from :meth:`to_dict`'s data; ``ValueError`` naming ``source`` for another format or field."""
        if d.get("format") != FORMAT:
            raise ValueError(f"{source} is not an agent spec of format {FORMAT!r} (format {d.get('format')!r})")
        names = {f for f in cls.__dataclass_fields__}
        unknown = sorted(set(d) - names - {"format"})
        if unknown:
            raise ValueError(f"{source}: unknown field(s) {unknown} of an agent spec")
        try:
            return cls(**{k: v for k, v in d.items() if k != "format"})
        except (TypeError, ValueError) as exc:
            raise ValueError(f"{source}: {exc}") from None

    @classmethod
    def from_run(cls, run: Mapping[str, Any], algo: str) -> AgentSpec:
        """The spec of a run recorded before ``agent.json`` existed, from its ``run.json`` fields."""
        config: Mapping[str, Any] = run["config"] if isinstance(run.get("config"), dict) else {}
        plant: Mapping[str, Any] = run["plant"] if isinstance(run.get("plant"), dict) else {}
        return cls(
            algo=str(run.get("algo", algo)).lower(),
            env_id=str(run.get("env_id") or HYDRO_ENV_ID),
            task=dict(plant.get("env_kwargs") or {}),
            features=run.get("features") or None,
            residual=run.get("residual") or None,
            normalize_obs=bool(config.get("normalize_obs", False)),
            normalize_reward=bool(config.get("normalize_reward", False)),
            gamma=float(config.get("gamma", 0.99)),
            itae_weight=float(config.get("itae_weight", 0.0)),
        )

    @classmethod
    def read(cls, path: Path) -> AgentSpec:
        """The spec in ``path`` (``agent.json``); ``ValueError`` naming the file."""
        try:
            data = json.loads(path.read_text())
        except (OSError, UnicodeDecodeError, json.JSONDecodeError) as exc:
            raise ValueError(f"cannot read {path}: {type(exc).__name__}: {exc}") from None
        if not isinstance(data, dict):
            raise ValueError(f"{path} does not hold a JSON object")
        return cls.from_dict(data, str(path))


def zoo_wrapper(env: Any, spec: Mapping[str, Any]) -> Any:
    """rl-zoo3's form of the spec: an ``env_wrapper`` that wraps each env as the agent's spec says.

    In a hyperparameters file (rl-zoo3 passes the keywords; ``format`` may be left out)::

        env_wrapper:
          - agents.spec.zoo_wrapper:
              spec: {algo: ppo, env_id: HydroSpeed-v1, residual: {base: tuned_pid_robust, scale: 0.3},
                     itae_weight: 10.0}

    The loader reads the same keywords back from the run's ``config.yml`` (``agents.policy.find_agent``), so the
    zoo run is scored with its base and features. Observation normalisation is rl-zoo3's own ``normalize``.
    """
    return AgentSpec.from_dict({"format": FORMAT, **spec}, ZOO_WRAPPER).wrap(env, shaping=True)


def find_spec(model: Path) -> Path | None:
    """The ``agent.json`` of the run a model belongs to: beside it, or up to two folders up (checkpoints)."""
    for folder in (model.parent, model.parent.parent, model.parent.parent.parent):
        if (folder / SPEC_NAME).is_file():
            return folder / SPEC_NAME
    return None


def write_spec(folder: Path, spec: AgentSpec) -> Path:
    """Write ``spec`` to ``<folder>/agent.json`` atomically; an existing different record is refused (written once).

    Raises:
        ValueError: ``folder`` already holds another record.
    """
    from agents.checkpoint import atomic_json

    path = folder / SPEC_NAME
    if path.is_file():
        if AgentSpec.read(path) == spec:
            return path
        raise ValueError(f"{path} already holds another agent spec; an agent's record is written once")
    atomic_json(path, spec.to_dict())
    return path
