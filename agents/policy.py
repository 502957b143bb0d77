"""Adapter and loader: a saved SB3 agent answers the same controller protocol as the PID baselines.

``predict(obs, state, episode_start, deterministic) -> (action, state)`` and ``reset(mask=None)``;
the observation is the raw env observation (the adapter applies the saved VecNormalize statistics
itself), the action the normalised voltage in [-1, 1]. A batch of observations (shape ``(B, 9)``)
gives a batch of actions, so a report runs many plants through one policy call.

:func:`load_agent` accepts a model file or a run folder, from ``train.py`` or from rl-zoo3, and
refuses, with an error that names the file, what would silently give a different policy: a run
that trained with observation normalisation whose statistics are missing, a model of another
algorithm than the caller asked for, or of another algorithm than its ``run.json`` says. A
residual run gets its PID base back either way: from ``run.json``'s ``residual`` (train.py) or
from the ``agents.residual`` wrapper its rl-zoo3 ``config.yml`` names (``agents/rl_zoo3_ppo_residual.yml``).

Loading unpickles nothing unless the caller passes ``trusted=True``: the weights come from the safe format
(``<stem>.safetensors`` + ``<stem>.policy.json``, statistics ``<stem>.vecnormalize.json``; :mod:`agents.safe`),
or from the zip's ``policy.pth`` read with ``torch.load(weights_only=True)`` and a network rebuilt from the
run's record or rl-zoo3 config; a statistics pickle (``*.vecnormalize.pkl``) is refused. A pickle runs whatever
code its author put in it, and the files of SB3's zip and of VecNormalize are pickles, so a folder from elsewhere
is safe to load by default and a folder one trusts may be loaded with ``trusted=True`` (SB3's own ``load``).
"""

from __future__ import annotations

import inspect
import json
import re
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from stable_baselines3.common.base_class import BaseAlgorithm
from stable_baselines3.common.vec_env import VecNormalize

from agents.factory import (
    HYDRO_ENV_ID,
    detect_algo,
    load_model,
    normalize_observation,
    read_vecnormalize,
    vecnormalize_path,
)
from agents.features import FeatureSpec
from agents.residual import ResidualActionWrapper, VecResidualAction
from agents.safe import (
    UNSAFE_HINT,
    SafePolicy,
    model_stem,
    read_policy,
    read_record,
    read_stats,
    read_zip_policy,
    safe_paths,
)
from agents.spec import FORMAT as SPEC_FORMAT
from agents.spec import ZOO_WRAPPER, AgentSpec, find_spec
from hydro_gym.envs.config import VERSIONS

__all__ = ["SB3Controller", "AgentFiles", "find_agent", "load_agent", "load_controller"]

#: Model files looked for in a run folder, in order: train.py's final model, rl-zoo3's final model
#: (``<run>/<env id>.zip``), the EvalCallback's best model.
_ZOO_IDS = tuple(VERSIONS)  # rl-zoo3 names a run's files after its env id
_MODEL_STEMS = ("model", *_ZOO_IDS, "best_model")
_MODEL_NAMES = tuple(f"{stem}.zip" for stem in _MODEL_STEMS)


class SB3Controller:
    """A trained SB3 policy behind the controller protocol.

    Args:
        model: the SB3 model, or the policy loaded without it (:class:`agents.safe.SafePolicy`): either
            answers ``predict(obs, deterministic=...)`` the same way.
        vecnormalize: observation statistics the model was trained with (None: raw observations).
        name: label for reports.
    """

    #: The policy is memoryless given the observation (which carries the error integral and the
    #: previous action), so one instance can serve a whole batch of plants.
    batched = True

    def __init__(
        self, model: BaseAlgorithm | SafePolicy, vecnormalize: VecNormalize | None = None, name: str = "sb3"
    ) -> None:
        self.model = model
        self.vecnormalize = vecnormalize
        self.name = name

    def reset(self, mask: Any = None) -> None:
        """Nothing to reset: the policy has no internal state."""

    def predict(
        self, obs: Any, state: Any = None, episode_start: Any = None, deterministic: bool = True
    ) -> tuple[np.ndarray, None]:
        """Normalised action(s) for observation(s); the second item is the (absent) recurrent state."""
        o = np.asarray(obs, dtype=np.float32)
        o = normalize_observation(self.vecnormalize, o)
        action, _ = self.model.predict(o, deterministic=deterministic)
        return np.asarray(action, dtype=np.float32), None

    def __repr__(self) -> str:
        return f"SB3Controller({type(self.model).__name__}, name={self.name!r})"


@dataclass(frozen=True)
class AgentFiles:
    """The files of one saved agent, and what its run recorded.

    Attributes:
        model: the SB3 ``.zip`` (for a model saved in the safe format only, its ``<stem>.policy.json``).
        algo: "ppo" | "sac", from the record or detected from the model file.
        stats: the VecNormalize statistics pickle (None: none; read only with ``trusted=True``).
        run_file: the run's ``run.json`` (None: not a train.py run, e.g. rl-zoo3).
        run: its contents ({} without one).
        zoo_config: an rl-zoo3 run's ``<run>/<env id>/config.yml`` (None: no such file, or a train.py run).
        zoo_residual: the residual setting read from that file's ``agents.residual`` wrapper, in
            ``run.json``'s layout (None: the zoo run has no residual wrapper).
        record: the safe format's ``<stem>.policy.json`` (None: not written; the zip's ``policy.pth`` is read).
        stats_json: the statistics as JSON, ``<stem>.vecnormalize.json`` (None: not written).
    """

    model: Path
    algo: str
    stats: Path | None
    run_file: Path | None
    run: dict[str, Any]
    zoo_config: Path | None = None
    zoo_residual: dict[str, Any] | None = None
    zoo_features: dict[str, Any] | None = None
    record: Path | None = None
    stats_json: Path | None = None
    spec: AgentSpec | None = None
    spec_file: Path | None = None

    def __post_init__(self) -> None:
        """Without a record, the spec from the older fields: ``run.json``, else the rl-zoo3 ``config.yml``."""
        if self.spec is None:
            object.__setattr__(self, "spec", _spec_of(self))

    @property
    def agent(self) -> AgentSpec:
        """The agent's spec (:mod:`agents.spec`): what loading builds around the policy."""
        assert self.spec is not None
        return self.spec

    @property
    def features(self) -> dict[str, Any] | None:
        """The precision-feature settings (``agents.features``) of the agent, or None (from its spec)."""
        return dict(self.agent.features) if self.agent.features else None

    @property
    def residual(self) -> dict[str, Any] | None:
        """The residual setting of the agent (base controller, scale, gains), or None (from its spec)."""
        return dict(self.agent.residual) if self.agent.residual else None

    @property
    def label(self) -> str:
        """What the agent is: ``ppo``, ``sac``, ``ppo_residual``, ..."""
        return self.agent.label


def _spec_of(files: AgentFiles) -> AgentSpec:
    """The spec of an agent saved before ``agent.json``: its ``run.json`` fields (train.py), else its rl-zoo3
    ``config.yml``'s wrappers and normalisation."""
    normalize = bool(_zoo_normalize(files.zoo_config)) if files.zoo_config is not None else False
    zoo = _zoo_spec(files.zoo_config, normalize) if files.zoo_config is not None and files.run_file is None else None
    if zoo is not None:
        if zoo.algo != files.algo:
            raise ValueError(f"{files.model} is a {files.algo.upper()} model but {files.zoo_config} says {zoo.algo!r}")
        return zoo
    try:
        if files.run_file is not None:
            return AgentSpec.from_run(files.run, files.algo)
        return AgentSpec(
            files.algo, _env_id(files), {}, files.zoo_features, files.zoo_residual, normalize_obs=normalize
        )
    except ValueError as exc:
        raise ValueError(f"{files.run_file or files.zoo_config or files.model}: {exc}") from None


def _read_run(model: Path) -> tuple[Path | None, dict[str, Any]]:
    """The ``run.json`` of the run a model belongs to: beside it, or up to two folders up (checkpoints)."""
    for folder in (model.parent, model.parent.parent, model.parent.parent.parent):
        f = folder / "run.json"
        if f.is_file():
            try:
                data = json.loads(f.read_text())
            except (OSError, UnicodeDecodeError, json.JSONDecodeError) as exc:
                raise ValueError(f"cannot read {f}: {exc}") from exc
            if not isinstance(data, dict):
                raise ValueError(f"{f} does not hold a JSON object")
            return f, data
    return None, {}


def _zoo_normalize(config: Path) -> bool | None:
    """Whether an rl-zoo3 ``config.yml`` records ``normalize`` (None: no such key)."""
    try:
        text = config.read_text()
    except (OSError, UnicodeDecodeError):
        return None
    # rl-zoo3 dumps an OrderedDict: "- - normalize\n  - true" (or a plain "normalize: ...")
    m = re.search(r"normalize['\"]?\s*(?::|\n\s*-)\s*([^\s#]+)", text)
    if m is None:
        return None
    return m.group(1).strip("'\"").lower() not in ("false", "null", "~", "none")


#: The wrappers of agents.residual an rl-zoo3 config may name, by config key: rl-zoo3 applies
#: ``env_wrapper`` to each env and ``vec_env_wrapper`` to the VecEnv inside VecNormalize; both add
#: ``scale`` times the agent's action to the base PID's, as :class:`ResidualController` does.
_ZOO_RESIDUAL_WRAPPERS = {
    "env_wrapper": "agents.residual.ResidualActionWrapper",
    "vec_env_wrapper": "agents.residual.VecResidualAction",
}


def _zoo_yaml(text: str) -> Any:
    """Parse an rl-zoo3 ``config.yml`` without executing it.

    rl-zoo3 dumps its hyperparameters as ``!!python/object/apply:collections.OrderedDict`` (a list of
    ``[key, value]`` pairs); a safe loader that reads that tag as a dict, and any other ``python/``
    tag as its plain YAML content, so parsing the file builds no object and runs no code (the other files
    of a folder are another matter: see :func:`load_agent`).
    """
    import yaml

    class _Loader(yaml.SafeLoader):
        pass

    def _python(loader: yaml.SafeLoader, suffix: str, node: yaml.Node) -> Any:
        if isinstance(node, yaml.MappingNode):
            data: Any = loader.construct_mapping(node, deep=True)
            args = data.get("args", []) if suffix.startswith("object/apply:") else None
        elif isinstance(node, yaml.SequenceNode):
            data = loader.construct_sequence(node, deep=True)
            args = data
        else:
            return loader.construct_scalar(node)  # type: ignore[arg-type]
        if suffix == "object/apply:collections.OrderedDict":
            pairs = args[0] if args else []
            return {k: v for k, v in pairs}
        return data

    _Loader.add_multi_constructor("tag:yaml.org,2002:python/", _python)
    return yaml.load(text, Loader=_Loader)  # a SafeLoader subclass: no object is built from a tag


def _zoo_wrappers(data: dict[str, Any], key: str) -> list[tuple[str, Any]]:
    """The ``(name, kwargs)`` of each wrapper under ``key`` in rl-zoo3 hyperparameters.

    rl-zoo3's forms: one entry or a list of them, each ``"module.Class"`` or ``{"module.Class": {kwargs}}``.
    """
    spec = data.get(key)
    out: list[tuple[str, Any]] = []
    for item in spec if isinstance(spec, list) else [] if spec is None else [spec]:
        if isinstance(item, str):
            out.append((item, {}))
        elif isinstance(item, dict) and len(item) == 1:
            ((name, kwargs),) = item.items()
            out.append((name, kwargs or {}))
    return out


def _zoo_parsed(config: Path, needle: str, label: str, why: str) -> dict[str, Any] | None:
    """An rl-zoo3 ``config.yml`` parsed, if its text names ``needle`` (None otherwise, or without the file).

    ``label`` names the wrapper in the errors.

    Raises:
        ValueError: unreadable, unparsable, not a mapping, or PyYAML missing (``why`` says what is at stake).
    """
    if not config.is_file():
        return None
    try:
        text = config.read_text()
    except (OSError, UnicodeDecodeError) as exc:
        raise ValueError(f"cannot read {config}: {exc}") from exc
    if needle not in text:
        return None
    try:
        data = _zoo_yaml(text)
    except ImportError:
        raise ValueError(f"{config} names {label}: reading it needs PyYAML (pip install -e '.[zoo]'); {why}") from None
    except Exception as exc:  # yaml.YAMLError and whatever a malformed file raises
        raise ValueError(f"cannot parse {config}: {type(exc).__name__}: {exc}") from exc
    if not isinstance(data, dict):
        raise ValueError(f"{config} does not hold rl-zoo3 hyperparameters (a mapping)")
    return data


def _zoo_residual(config: Path) -> dict[str, Any] | None:
    """The residual setting of an rl-zoo3 run, from the ``agents.residual`` wrapper its ``config.yml`` names.

    Returns ``{"base", "scale", "gains", "friction_compensation", "speed_deadband", "reference_jump_rate", "task"}``
    (``run.json``'s ``residual`` layout; what the config leaves out is the wrapper's default, as rl-zoo3 built
    it), or None: no ``config.yml``, or no residual wrapper in it.

    Raises:
        ValueError: the file is unreadable, names a residual wrapper but PyYAML is not installed,
            names two, or gives the wrapper an argument it does not take.
    """
    data = _zoo_parsed(
        config,
        "agents.residual.",
        "an agents.residual wrapper",
        "without it the agent would be scored without its PID base",
    )
    if data is None:
        return None
    found = [
        (key, kwargs)
        for key, wrapper in _ZOO_RESIDUAL_WRAPPERS.items()
        for name, kwargs in _zoo_wrappers(data, key)
        if name == wrapper
    ]
    if not found:
        return None
    if len(found) > 1:
        raise ValueError(f"{config} names {len(found)} residual wrappers ({[k for k, _ in found]}); expected one")
    key, kwargs = found[0]
    if not isinstance(kwargs, dict):
        raise ValueError(f"{config}: the arguments of {_ZOO_RESIDUAL_WRAPPERS[key]} are not a mapping: {kwargs!r}")
    cls = ResidualActionWrapper if key == "env_wrapper" else VecResidualAction
    params = dict(list(inspect.signature(cls).parameters.items())[1:])  # all but the env / venv
    unknown = sorted(set(kwargs) - set(params))
    if unknown:
        raise ValueError(f"{config}: {_ZOO_RESIDUAL_WRAPPERS[key]} takes no argument(s) {unknown}")
    setting = {n: kwargs.get(n, p.default) for n, p in params.items()}
    try:
        setting["scale"] = float(setting["scale"])
    except (TypeError, ValueError):
        wrapper = _ZOO_RESIDUAL_WRAPPERS[key]
        raise ValueError(f"{config}: {wrapper}'s scale is not a number: {setting['scale']!r}") from None
    return setting


def _zoo_spec(config: Path, normalize: bool) -> AgentSpec | None:
    """The spec an rl-zoo3 run's ``config.yml`` gives :func:`agents.spec.zoo_wrapper` (None: it names none), with
    rl-zoo3's ``normalize``.

    Raises:
        ValueError: naming the file: the wrapper named twice, or a spec that is not one.
    """
    data = _zoo_parsed(config, ZOO_WRAPPER, ZOO_WRAPPER, "without it the agent would be scored without its spec")
    found = [kwargs for name, kwargs in _zoo_wrappers(data or {}, "env_wrapper") if name == ZOO_WRAPPER]
    if not found:
        return None
    if len(found) > 1 or not isinstance(found[0], dict) or not isinstance(found[0].get("spec"), dict):
        raise ValueError(f"{config}: {ZOO_WRAPPER} must be named once, with a mapping 'spec'")
    fields = {"format": SPEC_FORMAT, "normalize_obs": normalize, **found[0]["spec"]}
    return AgentSpec.from_dict(fields, f"{config}: {ZOO_WRAPPER}")


def _zoo_features(config: Path) -> dict[str, Any] | None:
    """The precision-feature settings of an rl-zoo3 run (its ``config.yml`` names ``PrecisionFeatures``).

    Returns the :class:`agents.features.FeatureSpec` settings as a dict (the wrapper's defaults for what
    the config leaves out), or None without such a wrapper.

    Raises:
        ValueError: the file names the wrapper but cannot be read, or gives it bad settings.
    """
    wrapper = "agents.features.PrecisionFeatures"
    data = _zoo_parsed(config, wrapper, wrapper, "without it the agent would be scored without its features")
    for name, kwargs in _zoo_wrappers(data or {}, "env_wrapper"):
        if name == wrapper:
            settings = (kwargs if isinstance(kwargs, dict) else {}).get("spec") or {}
            try:
                return FeatureSpec.from_dict(dict(settings)).to_dict()
            except (TypeError, ValueError) as exc:
                raise ValueError(f"{config}: {wrapper}: {exc}") from None
    return None


def _stem(p: Path) -> Path:
    """The model stem of a run folder (its first model of :data:`_MODEL_STEMS`) or of a model file."""
    if p.is_dir():
        found = [p / n for n in _MODEL_STEMS if (p / f"{n}.zip").is_file() or safe_paths(p / n)[2].is_file()]
        if not found:
            raise ValueError(f"{p} holds no agent: none of {', '.join(_MODEL_NAMES)} (nor their .policy.json)")
        return found[0]
    if p.is_file() or p.with_name(p.name + ".zip").is_file():
        return model_stem(p if p.is_file() else p.with_name(p.name + ".zip"))
    raise ValueError(f"agent {p} does not exist (give a model .zip or a run folder)")


def _stats(
    model: Path,
    zp: Path,
    zoo_dir: Path,
    stats_json: Path,
    recorded_in: Path | None,
    spec: AgentSpec | None,
    run: dict[str, Any],
) -> Path | None:
    """The statistics pickle of a model (None: none); a run that normalised and has no statistics is refused."""
    own = vecnormalize_path(zp)
    candidates = (own, zoo_dir / "vecnormalize.pkl", model.parent / "vecnormalize.pkl")
    stats = next((c for c in candidates if c.is_file()), None)
    if stats is not None or stats_json.is_file():
        return stats
    if recorded_in is not None:
        normalized = spec.normalize_obs if spec is not None else bool(run.get("config", {}).get("normalize_obs"))
        if normalized:
            raise ValueError(
                f"{model}: its run trained with observation normalisation ({recorded_in}: normalize_obs) "
                f"but the statistics file {own} is missing (and so is {stats_json.name})"
            )
    elif _zoo_normalize(zoo_dir / "config.yml"):
        raise ValueError(
            f"{model}: its rl-zoo3 run normalised observations ({zoo_dir / 'config.yml'}: normalize) "
            f"but the statistics file {zoo_dir / 'vecnormalize.pkl'} is missing"
        )
    return None


def find_agent(path: str | Path) -> AgentFiles:
    """Resolve a model file or a run folder into its model, statistics and run record.

    * A folder: its ``model``, else rl-zoo3's ``<env id>``, else ``best_model``: each a ``.zip`` or the safe
      format's ``.policy.json`` record (:mod:`agents.safe`).
    * Statistics: ``<stem>.vecnormalize.json`` beside the model (the safe format), and the pickles:
      ``<stem>.vecnormalize.pkl`` beside the model (train.py), else rl-zoo3's ``<run>/<env id>/vecnormalize.pkl``,
      else ``vecnormalize.pkl`` beside the model.
    * A run that trained with observation normalisation (``run.json`` ``config.normalize_obs``,
      or rl-zoo3's ``config.yml`` ``normalize``) and has no statistics is refused, naming the file
      expected; so is a model whose algorithm differs from its ``run.json``'s (or its record's).
    * An rl-zoo3 run (no ``run.json``) whose ``config.yml`` names ``agents.residual.ResidualActionWrapper``
      (or ``VecResidualAction``) is a residual agent: :attr:`AgentFiles.residual` holds the wrapper's
      base, scale, gains and friction compensation, and :func:`load_agent` puts the base back.

    Reads JSON and YAML (safely) only: nothing here unpickles.

    Raises:
        ValueError: with the offending path in the message.
    """
    stem = _stem(Path(path))
    zp = stem.with_name(stem.name + ".zip")
    _, stats_json, record = safe_paths(stem)
    model = zp if zp.is_file() else record
    if record.is_file():
        algo = str(read_record(record)["algo"])
        if zp.is_file() and detect_algo(zp) != algo:
            raise ValueError(f"{zp} is a {detect_algo(zp).upper()} model but its {record} says {algo!r}")
    else:
        algo = detect_algo(zp)
    run_file, run = _read_run(model)
    spec_file = find_spec(model)
    spec = AgentSpec.read(spec_file) if spec_file is not None else None
    if spec is not None and spec.algo != algo:
        raise ValueError(f"{model} is a {algo.upper()} model but its {spec_file} says {spec.algo!r}")
    run_algo = str(run.get("algo", algo)).lower()
    if run_algo != algo:
        raise ValueError(f"{model} is a {algo.upper()} model but its {run_file} says {run_algo!r}")

    # rl-zoo3's <run>/<env id>/ (the model is <run>/<env id>.zip)
    zoo_dir = model.parent / (stem.name if stem.name in _ZOO_IDS else HYDRO_ENV_ID)
    if not zoo_dir.is_dir():
        zoo_dir = next((model.parent / i for i in _ZOO_IDS if (model.parent / i).is_dir()), zoo_dir)
    stats = _stats(model, zp, zoo_dir, stats_json, spec_file or run_file, spec, run)
    zoo_config = zoo_dir / "config.yml" if run_file is None and (zoo_dir / "config.yml").is_file() else None
    zoo_residual = _zoo_residual(zoo_config) if zoo_config is not None else None
    zoo_features = _zoo_features(zoo_config) if zoo_config is not None else None
    return AgentFiles(
        model,
        algo,
        stats,
        run_file,
        run,
        zoo_config,
        zoo_residual,
        zoo_features,
        record if record.is_file() else None,
        stats_json if stats_json.is_file() else None,
        spec,
        spec_file,
    )


def _load_stats(path: Path, trusted: bool = False) -> VecNormalize:
    """VecNormalize statistics (no env attached), for inference only: JSON, or with ``trusted`` a pickle."""
    if path.name.endswith(".json"):
        return read_stats(path)
    if not trusted:
        raise ValueError(f"{path} is a pickle (VecNormalize statistics) and loading it can run code; {UNSAFE_HINT}")
    return read_vecnormalize(path)


def _env_id(files: AgentFiles) -> str:
    """The env the agent was trained on: its run.json's, its rl-zoo3 folder's, its file's name, else v0."""
    if files.run.get("env_id"):
        return str(files.run["env_id"])
    if files.zoo_config is not None and files.zoo_config.parent.name in _ZOO_IDS:
        return files.zoo_config.parent.name
    stem = files.model.name.split(".")[0]
    return stem if stem in _ZOO_IDS else HYDRO_ENV_ID


def _spaces(files: AgentFiles) -> tuple[Any, Any]:
    """The observation and action spaces the agent trained with, from its env built by its spec."""
    try:
        env = files.agent.env_fn()()
    except Exception as exc:  # the env's own validation of the recorded keywords
        env_id = files.agent.env_id
        raise ValueError(f"{files.model}: cannot build its env {env_id} to rebuild the network: {exc}") from None
    try:
        return env.observation_space, env.action_space
    finally:
        env.close()


def _zoo_policy_kwargs(files: AgentFiles) -> dict[str, Any] | None:
    """The ``policy_kwargs`` of an rl-zoo3 run's ``config.yml`` (its Python text read as literals), or None."""
    from agents.safe import literal_kwargs

    if files.zoo_config is None:
        return None
    data = _zoo_parsed(files.zoo_config, "policy_kwargs", "policy_kwargs", "the network cannot be rebuilt")
    text = (data or {}).get("policy_kwargs")
    if text is None:
        return None
    return literal_kwargs(str(text), files.zoo_config) if isinstance(text, str) else dict(text)


def _load_model(files: AgentFiles, n_obs: int, n_act: int, trusted: bool) -> tuple[Any, VecNormalize | None]:
    """The model (or the policy alone) and its statistics; see :func:`load_agent`."""
    if trusted and files.model.suffix == ".zip":
        model: Any = load_model(files.model, algo=files.algo, observation_shape=(n_obs,), action_shape=(n_act,))
        stats = files.stats or files.stats_json
        return model, _load_stats(stats, trusted=True) if stats is not None else None
    if files.record is not None:
        model, vn = read_policy(files.record)
    else:
        stats = files.stats_json or files.stats
        vn = _load_stats(stats) if stats is not None else None
        obs_space, act_space = _spaces(files)
        model = read_zip_policy(files.model, files.algo, obs_space, act_space, _zoo_policy_kwargs(files))
    for what, want, got in (
        ("observation", (n_obs,), model.observation_space.shape),
        ("action", (n_act,), model.action_space.shape),
    ):
        if tuple(want) != tuple(got or ()):
            raise ValueError(f"model {files.model} has {what} shape {got}, expected {want} (trained on another env?)")
    return model, vn


def load_agent(path: str | Path, algo: str | None = None, name: str | None = None, trusted: bool = False) -> Any:
    """Load a saved agent (a model ``.zip`` or a run folder) as a protocol controller.

    Nothing is unpickled unless ``trusted``: the policy comes from the safe format (``<stem>.policy.json``,
    ``<stem>.safetensors``, ``<stem>.vecnormalize.json``), else from the zip's ``policy.pth`` read as plain
    tensors (``weights_only``) into a network rebuilt from the run's record (run.json or rl-zoo3 config.yml).
    Statistics that exist only as a pickle are refused (one line naming the file and ``trusted=True``).

    Args:
        path: see :func:`find_agent`.
        algo: the algorithm the caller expects ("ppo" | "sac"); a model of another is refused.
        name: label for reports; default the agent's own (:attr:`AgentFiles.label`).
        trusted: load with SB3's own ``load`` and unpickle the statistics, as SB3 and rl-zoo3 do. A pickle
            (the zip's cloudpickled fields, ``*.vecnormalize.pkl``) runs any code its author put in it, even
            while the agent then loads normally: only for folders one made or trusts.

    Returns:
        An :class:`SB3Controller`, or for a residual run an ``agents.residual.ResidualController``
        around its base PID; either has ``files`` (the :class:`AgentFiles`) and ``name``.

    Raises:
        ValueError: missing, corrupt, of another algorithm, missing its statistics, not a HydroSpeed
            policy, or (without ``trusted``) only loadable by unpickling.
    """
    files = find_agent(path)
    if algo is not None and algo.lower() != files.algo:
        raise ValueError(f"{files.model} is a {files.algo.upper()} model, not {algo.upper()}")
    label = name or files.label
    model, vn = _load_model(files, files.agent.observation_size, 1, trusted)
    ctrl: Any = files.agent.controller(SB3Controller(model, vn, name=label), label)
    ctrl.files = files
    return ctrl


#: The former name (``agents/__init__.py`` and ``tests/test_train.py`` still import it);
#: the report's public loader is ``report.load_controller(name_or_path)``.
load_controller = load_agent
