"""Factories for the SB3 agents: vectorised envs, models, saving and loading.

File layout of a saved agent (everything a controller needs sits beside the model)::

    <name>.zip                   the SB3 model (policy weights, spaces, hyperparameters; SB3's ``PPO.load``, resume)
    <name>.vecnormalize.pkl      observation-normalisation statistics (only if the agent used them; SB3's pickle)
    <name>.safetensors           the policy's weights               } the safe format (:mod:`agents.safe`): what
    <name>.vecnormalize.json     the statistics (if any), as JSON   } ``agents.policy.load_agent`` reads; nothing
    <name>.policy.json           the record that rebuilds the net   } in them can run code when loaded
    run.json                     args, plant parameters, versions (written by ``train.py``)

:func:`load_model` and :func:`load_vecnormalize` are SB3's own loaders: they unpickle (the zip's cloudpickled
fields, the statistics pickle), so they are for files one made; loading an agent from elsewhere goes through
``agents.policy.load_agent``, which does not.
"""

from __future__ import annotations

import json
import pickle
import zipfile
from collections.abc import Callable
from pathlib import Path
from typing import Any

import gymnasium
import numpy as np
from stable_baselines3 import PPO, SAC
from stable_baselines3.common.base_class import BaseAlgorithm
from stable_baselines3.common.monitor import Monitor
from stable_baselines3.common.vec_env import DummyVecEnv, SubprocVecEnv, VecEnv, VecNormalize

from agents.config import PPOConfig, SACConfig, config_for

__all__ = [
    "ALGO_CLASSES",
    "HYDRO_ENV_ID",
    "make_env_fn",
    "wrap_env",
    "make_vec_env",
    "default_vec",
    "VEC_KINDS",
    "make_model",
    "save_agent",
    "load_model",
    "load_vecnormalize",
    "vecnormalize_path",
    "detect_algo",
]

HYDRO_ENV_ID = "HydroSpeed-v0"
ALGO_CLASSES: dict[str, type[BaseAlgorithm]] = {"ppo": PPO, "sac": SAC}


def _make_single(env_id: str, env_kwargs: dict[str, Any]) -> gymnasium.Env:
    """One env (HydroSpeed truncates on its own clock: no TimeLimit to match)."""
    return gymnasium.make(env_id, **env_kwargs)


def make_env_fn(
    env_id: str,
    env_kwargs: dict[str, Any] | None = None,
    monitor: bool = True,
    residual: dict[str, Any] | None = None,
    itae_weight: float = 0.0,
    features: dict[str, Any] | None = None,
) -> Callable[[], Any]:
    """A thunk building one monitored env (picklable, so it also works with ``SubprocVecEnv``).

    ``residual`` (``{"base": "tuned_pid", "scale": 0.3}``) wraps the env so the agent's action is a
    correction on top of that PID (:mod:`agents.residual`); ``itae_weight > 0`` adds the ITAE-like
    reward term of :class:`agents.shaping.TimeWeightedError`.
    """
    kwargs = dict(env_kwargs or {})

    def thunk() -> Any:
        env = wrap_env(_make_single(env_id, kwargs), residual, itae_weight, features)
        return Monitor(env) if monitor else env

    return thunk


def wrap_env(
    env: gymnasium.Env,
    residual: dict[str, Any] | None = None,
    itae_weight: float = 0.0,
    features: dict[str, Any] | None = None,
) -> gymnasium.Env:
    """The agent's wrappers around one env, innermost first: the residual base, the ITAE-like reward term (its
    episode length from the env's task), the precision features."""
    if residual:
        from agents.residual import ResidualActionWrapper, wrapper_kwargs

        env = ResidualActionWrapper(env, **wrapper_kwargs(residual))
    if itae_weight > 0.0:
        from agents.shaping import TimeWeightedError

        cfg = getattr(env.unwrapped, "config", None)
        env = TimeWeightedError(env, itae_weight, float(getattr(cfg, "episode_seconds", 2.0)))
    if features:
        from agents.features import FeatureSpec, PrecisionFeatures

        env = PrecisionFeatures(env, FeatureSpec.from_dict(features))
    return env


VEC_KINDS = ("native", "dummy", "subproc")


def default_vec() -> str:
    """``native`` when :mod:`hydro_gym.sb3` (the batched SB3 VecEnv) is installed, else ``dummy``."""
    import importlib.util

    return "native" if importlib.util.find_spec("hydro_gym.sb3") is not None else "dummy"


def _native_vec_env(
    env_id: str,
    n_envs: int,
    seed: int,
    env_kwargs: dict[str, Any],
    residual: dict[str, Any] | None,
    itae_weight: float,
    features: dict[str, Any] | None,
) -> VecEnv:
    """:class:`hydro_gym.sb3.HydroSpeedVecEnv` with the batched forms of the wrappers :func:`make_env_fn` applies."""
    from stable_baselines3.common.vec_env import VecMonitor

    from hydro_gym.envs.config import VERSIONS
    from hydro_gym.sb3 import HydroSpeedVecEnv

    if env_id.split(":")[-1] not in VERSIONS:
        raise ValueError(f"vec 'native' runs the HydroSpeed ids {sorted(VERSIONS)}, not {env_id!r}; use 'dummy'")
    # the ITAE-like shaping reads reference, speed and time from each env's info
    native = HydroSpeedVecEnv(
        n_envs, seed=seed, full_info=itae_weight > 0.0, env_id=env_id.split(":")[-1], **env_kwargs
    )
    venv: VecEnv = VecMonitor(native)
    if itae_weight > 0.0:
        from agents.shaping import VecTimeWeightedError

        venv = VecTimeWeightedError(venv, itae_weight, float(env_kwargs.get("episode_seconds", 2.0)))
    if residual:
        from agents.residual import VecResidualAction, wrapper_kwargs

        venv = VecResidualAction(venv, **wrapper_kwargs(residual))
    if features:
        from agents.features import FeatureSpec, VecPrecisionFeatures

        venv = VecPrecisionFeatures(venv, FeatureSpec.from_dict(features))
    return venv


def make_vec_env(
    env_id: str = HYDRO_ENV_ID,
    n_envs: int = 1,
    seed: int = 0,
    env_kwargs: dict[str, Any] | None = None,
    normalize_obs: bool = False,
    normalize_reward: bool = False,
    gamma: float = 0.99,
    training: bool = True,
    subproc: bool = False,
    residual: dict[str, Any] | None = None,
    itae_weight: float = 0.0,
    vec: str | None = None,
    features: dict[str, Any] | None = None,
) -> VecEnv:
    """An SB3 VecEnv of ``n_envs`` plants, env ``i`` seeded ``seed + i``, optionally VecNormalize-d.

    ``vec``: ``dummy`` (SB3's ``make_vec_env`` of single envs, one process), ``subproc`` (the same in worker
    processes) or ``native`` (:class:`hydro_gym.sb3.HydroSpeedVecEnv`, every plant stepped in one batched
    call; HydroSpeed ids only, a residual base through :class:`agents.residual.VecResidualAction`). Default
    ``dummy`` here (``subproc=True`` means ``subproc``); ``train.py`` chooses :func:`default_vec`.
    """
    from stable_baselines3.common.env_util import make_vec_env as sb3_make_vec_env

    kind = vec or ("subproc" if subproc else "dummy")
    if kind not in VEC_KINDS:
        raise ValueError(f"vec must be one of {VEC_KINDS}, got {kind!r}")
    if kind == "native":
        venv = _native_vec_env(env_id, n_envs, seed, dict(env_kwargs or {}), residual, itae_weight, features)
    else:
        from agents.checkpoint import StateSnapshot

        # SB3's make_vec_env seeds env i with seed + i, wraps each in Monitor, then in StateSnapshot (the
        # outermost wrapper, so a checkpoint can pickle the whole stack out of any worker process).
        venv = sb3_make_vec_env(
            make_env_fn(
                env_id, env_kwargs, monitor=False, residual=residual, itae_weight=itae_weight, features=features
            ),
            n_envs=n_envs,
            seed=seed,
            vec_env_cls=SubprocVecEnv if kind == "subproc" and n_envs > 1 else DummyVecEnv,
            wrapper_class=StateSnapshot,
        )
    venv.seed(seed)
    venv.action_space.seed(seed)
    if normalize_obs or normalize_reward:
        venv = VecNormalize(
            venv, training=training, norm_obs=normalize_obs, norm_reward=normalize_reward and training, gamma=gamma
        )
    return venv


def make_model(
    algo: str,
    env: VecEnv,
    seed: int,
    config: PPOConfig | SACConfig | None = None,
    tensorboard_log: str | None = None,
    verbose: int = 0,
    device: str = "cpu",
) -> BaseAlgorithm:
    """A fresh SB3 model of ``algo`` ("ppo" | "sac") on ``env`` with the hyperparameters of ``config``."""
    algo = algo.lower()
    cfg = config if config is not None else config_for(algo)
    cls = ALGO_CLASSES[algo]
    return cls(
        "MlpPolicy",
        env,
        seed=seed,
        tensorboard_log=tensorboard_log,
        verbose=verbose,
        device=device,
        **cfg.sb3_kwargs(),
    )


def vecnormalize_path(model_path: str | Path) -> Path:
    """Where the VecNormalize statistics of the model at ``model_path`` live: ``<stem>.vecnormalize.pkl``."""
    p = Path(model_path)
    stem = p.name[:-4] if p.name.endswith(".zip") else p.name
    return p.with_name(stem + ".vecnormalize.pkl")


def _zip_path(path: str | Path) -> Path:
    p = Path(path)
    return p if p.suffix == ".zip" else p.with_name(p.name + ".zip")


def save_agent(model: BaseAlgorithm, path: str | Path) -> Path:
    """Save ``model`` to ``path`` (``.zip``) and its VecNormalize stats beside it, if it has any, atomically.

    Beside them the safe format (:func:`agents.safe.safe_files`): weights, statistics as JSON, and the record,
    written last (a reader that finds a record finds the files it lists, or refuses naming the one that differs).
    """
    import io

    from agents.checkpoint import atomic_write_bytes
    from agents.safe import safe_files

    zp = _zip_path(path)
    zp.parent.mkdir(parents=True, exist_ok=True)
    buf = io.BytesIO()
    model.save(buf)
    atomic_write_bytes(zp, buf.getvalue())  # a reader (or a kill) never sees half a model
    vn = model.get_vec_normalize_env()
    if vn is not None:
        atomic_write_bytes(vecnormalize_path(zp), pickle.dumps(vn))
    for name, data in safe_files(model.policy, vn, zp.name[:-4]).items():
        atomic_write_bytes(zp.with_name(name), data)
    return zp


def detect_algo(path: str | Path) -> str:
    """The algorithm ("ppo" | "sac") of a saved model, from the policy class recorded in the zip."""
    zp = _zip_path(path)
    try:
        with zipfile.ZipFile(zp) as zf:
            data = json.loads(zf.read("data"))
    except (OSError, zipfile.BadZipFile, KeyError, json.JSONDecodeError, UnicodeDecodeError) as exc:
        raise ValueError(f"{zp} is not a readable stable-baselines3 model file ({type(exc).__name__}: {exc})") from exc
    policy = data.get("policy_class", {})
    module = str(policy.get("__module__", "")) if isinstance(policy, dict) else ""
    if ".sac." in module:
        return "sac"
    if ".common." in module or ".ppo." in module:
        return "ppo"
    raise ValueError(f"{zp}: cannot tell the algorithm from policy module {module!r}; pass algo= explicitly")


def load_model(
    path: str | Path,
    algo: str | None = None,
    env: VecEnv | None = None,
    device: str = "cpu",
    observation_shape: tuple[int, ...] | None = None,
    action_shape: tuple[int, ...] | None = None,
) -> BaseAlgorithm:
    """Load an SB3 model; any failure (missing, corrupt, wrong algorithm or spaces) is a ``ValueError`` naming the file.

    SB3's ``load``: it unpickles the zip's cloudpickled fields (a crafted zip runs code), so only for files one
    made or trusts; ``agents.policy.load_agent`` loads an agent without it.

    Args:
        path: the ``.zip`` (the suffix may be omitted).
        algo: "ppo" or "sac"; detected from the file when omitted.
        env: optional env to attach (SB3 checks that its spaces match the model's).
        device: torch device.
        observation_shape: if given, the model's observation shape must equal it.
        action_shape: if given, the model's action shape must equal it.
    """
    zp = _zip_path(path)
    if not zp.is_file():
        raise ValueError(f"model file {zp} does not exist")
    name = algo.lower() if algo is not None else detect_algo(zp)
    if name not in ALGO_CLASSES:
        raise ValueError(f"unknown algorithm {algo!r} for {zp}; choose one of {sorted(ALGO_CLASSES)}")
    try:
        model = ALGO_CLASSES[name].load(zp, env=env, device=device)
    except Exception as exc:  # SB3 raises many types (zip, pickle, torch, space mismatch): one clear error
        first = (str(exc).strip().splitlines() or [""])[0]  # torch's weights_only refusal runs to a page
        raise ValueError(f"cannot load {name.upper()} model from {zp}: {type(exc).__name__}: {first}") from exc
    for what, want, got in (
        ("observation", observation_shape, model.observation_space.shape),
        ("action", action_shape, model.action_space.shape),
    ):
        if want is not None and tuple(want) != tuple(got or ()):
            raise ValueError(f"model {zp} has {what} shape {got}, expected {tuple(want)} (trained on another env?)")
    return model


def load_vecnormalize(model_path: str | Path) -> VecNormalize | None:
    """The VecNormalize statistics saved beside a model (no env attached), or None if there are none.

    Unpickles ``<stem>.vecnormalize.pkl`` (a crafted file runs code): only for files one made or trusts;
    :func:`agents.safe.read_stats` reads the JSON statistics without it.
    """
    vp = vecnormalize_path(_zip_path(model_path))
    return read_vecnormalize(vp) if vp.is_file() else None


def unpickle_vecnormalize(path: Path) -> VecNormalize:
    """VecNormalize statistics from a pickle as they were saved (no env attached); ``ValueError`` naming the file.

    Unpickles: only for a file one made or trusts.
    """
    try:
        with path.open("rb") as fh:
            vn = pickle.load(fh)
    except Exception as exc:
        raise ValueError(f"cannot load VecNormalize statistics from {path}: {type(exc).__name__}: {exc}") from exc
    if not isinstance(vn, VecNormalize):
        raise ValueError(f"{path} does not hold VecNormalize statistics (got {type(vn).__name__})")
    return vn


def read_vecnormalize(path: Path) -> VecNormalize:
    """VecNormalize statistics from a pickle (no env attached), frozen for inference; ``ValueError`` naming the file.

    Unpickles: only for a file one made or trusts.
    """
    vn = unpickle_vecnormalize(path)
    vn.training = False
    vn.norm_reward = False
    return vn


def normalize_observation(vn: VecNormalize | None, obs: np.ndarray) -> np.ndarray:
    """Apply saved VecNormalize statistics to an observation (identity when ``vn`` is None)."""
    if vn is None or not vn.norm_obs:
        return obs
    return np.asarray(vn.normalize_obs(obs), dtype=np.float32)
