"""Agents stored and loaded without unpickling: weights as safetensors, statistics and record as JSON.

Beside a model ``<stem>.zip`` (SB3's own file, kept for ``PPO.load`` and for resuming) the project writes

    <stem>.safetensors         the policy's ``state_dict`` (safetensors: a JSON header and raw tensors, no code)
    <stem>.vecnormalize.json   the VecNormalize statistics, if the agent normalised its observations
    <stem>.policy.json         the record that rebuilds the network: algorithm, SB3 policy class, observation and
                               action spaces, the policy's constructor keywords, and the size and sha256 of the
                               two files above; written last, so a record always describes the files beside it

:func:`read_policy` rebuilds the policy from the record (classes only from the allow-lists below) and loads the
weights into it; :func:`read_zip_policy` does the same for a model that has only SB3's zip (older runs, rl-zoo3
runs), reading ``policy.pth`` with ``torch.load(weights_only=True)`` and none of the zip's cloudpickled fields;
:func:`read_stats` gives a frozen VecNormalize from the JSON statistics. None of them unpickles anything.
"""

from __future__ import annotations

import hashlib
import io
import json
import math
import zipfile
from pathlib import Path
from typing import Any

import numpy as np
import torch
from gymnasium import spaces
from stable_baselines3.common.policies import ActorCriticPolicy, BasePolicy
from stable_baselines3.common.running_mean_std import RunningMeanStd
from stable_baselines3.common.torch_layers import FlattenExtractor
from stable_baselines3.common.vec_env import VecNormalize
from stable_baselines3.sac.policies import SACPolicy

__all__ = [
    "FORMAT",
    "SafePolicy",
    "safe_paths",
    "model_stem",
    "literal_kwargs",
    "safe_files",
    "read_policy",
    "read_zip_policy",
    "read_stats",
    "read_record",
    "UNSAFE_HINT",
    "SAFE_NAMES",
]

FORMAT = "hydro_gym.agent/1"
_TORCH_SAFE = (2, 10)  # the first torch whose weights_only unpickler has no known bypass
STATS_FORMAT = "hydro_gym.vecnormalize/1"

#: How a refusal ends: the two ways on (both unpickle, so both only for files one trusts).
UNSAFE_HINT = (
    "pass trusted=True only for a folder you trust (it unpickles), "
    "or convert a folder you made with python -m agents.convert"
)

#: The policy classes a record may name, per algorithm (SB3's ``MlpPolicy`` of each).
_POLICIES: dict[str, dict[str, type[BasePolicy]]] = {
    "ppo": {"ActorCriticPolicy": ActorCriticPolicy},
    "sac": {"SACPolicy": SACPolicy},
}


def _qualname(cls: type) -> str:
    return f"{cls.__module__}.{cls.__qualname__}"


#: The classes a record's constructor keywords may name (activation, optimiser, features extractor):
#: looked up by exact dotted name, never imported by name.
_CLASSES: dict[str, type] = {
    _qualname(c): c
    for c in (
        torch.nn.Tanh, torch.nn.ReLU, torch.nn.ELU, torch.nn.LeakyReLU, torch.nn.GELU, torch.nn.SiLU,
        torch.nn.Sigmoid, torch.nn.Softplus, torch.nn.Mish, torch.nn.SELU, torch.nn.Identity,
        torch.optim.Adam, torch.optim.AdamW, torch.optim.SGD, torch.optim.RMSprop,
        FlattenExtractor,
    )
}  # fmt: skip

#: The zoo config's short names of the activations (rl-zoo3 writes ``activation_fn=nn.ReLU``).
_ZOO_NAMES = {
    f"{prefix}{c.__name__}": c
    for c in _CLASSES.values()
    if issubclass(c, torch.nn.Module) and c is not FlattenExtractor
    for prefix in ("nn.", "th.nn.", "torch.nn.")
}


class SafePolicy:
    """An SB3 policy rebuilt without unpickling, answering like its algorithm (``BaseAlgorithm.predict``).

    Args:
        policy: the SB3 policy, weights loaded, on the CPU.
        algo: "ppo" | "sac".
        source: the file the weights came from (for messages).
    """

    def __init__(self, policy: BasePolicy, algo: str, source: Path) -> None:
        self.policy = policy
        self.algo = algo
        self.source = source

    @property
    def observation_space(self) -> spaces.Space:
        """The policy's observation space."""
        return self.policy.observation_space

    @property
    def action_space(self) -> spaces.Space:
        """The policy's action space."""
        return self.policy.action_space

    def predict(
        self, observation: Any, state: Any = None, episode_start: Any = None, deterministic: bool = False
    ) -> tuple[np.ndarray, Any]:
        """What ``BaseAlgorithm.predict`` returns: it hands the call to its policy the same way."""
        return self.policy.predict(observation, state, episode_start, deterministic)

    def __repr__(self) -> str:
        return f"SafePolicy({self.algo.upper()}, {type(self.policy).__name__}, from {self.source})"


# --------------------------------------------------------------------------- paths
def model_stem(model_path: str | Path) -> Path:
    """``<folder>/<stem>`` of a model ``<stem>.zip``, its record ``<stem>.policy.json`` or weights."""
    p = Path(model_path)
    for suffix in (".zip", ".policy.json", ".safetensors"):
        if p.name.endswith(suffix):
            return p.with_name(p.name[: -len(suffix)])
    return p


#: The safe files of train.py's ``model.zip``, in the order they are written.
SAFE_NAMES = ("model.safetensors", "model.vecnormalize.json", "model.policy.json")


def safe_paths(model_path: str | Path) -> tuple[Path, Path, Path]:
    """``(weights, statistics, record)`` beside the model ``<stem>.zip`` (or its record, or the bare stem)."""
    s = model_stem(model_path)
    return (
        s.with_name(s.name + ".safetensors"),
        s.with_name(s.name + ".vecnormalize.json"),
        s.with_name(s.name + ".policy.json"),
    )


# --------------------------------------------------------------------------- writing
def _space_json(space: spaces.Space, what: str) -> dict[str, Any]:
    if not isinstance(space, spaces.Box):
        raise ValueError(f"the {what} space is a {type(space).__name__}; the safe format stores Box spaces only")
    return {
        "type": "Box",
        "shape": list(space.shape),
        "dtype": str(space.dtype),
        "low": np.asarray(space.low, dtype=np.float64).ravel().tolist(),
        "high": np.asarray(space.high, dtype=np.float64).ravel().tolist(),
    }


def _encode(key: str, value: Any) -> Any:
    if isinstance(value, type):
        name = _qualname(value)
        if name not in _CLASSES:
            raise ValueError(f"policy keyword {key}={name} is not one of the classes the safe format names")
        return {"class": name}
    if value is None or isinstance(value, (bool, int, float, str)):
        return value
    if isinstance(value, (list, tuple)):
        return [_encode(key, v) for v in value]
    if isinstance(value, dict):
        return {str(k): _encode(key, v) for k, v in value.items()}
    raise ValueError(f"policy keyword {key}={value!r} cannot be stored as JSON")


def _policy_kwargs(policy: BasePolicy) -> dict[str, Any]:
    """The policy's constructor keywords (SB3's own list) but the spaces and the schedule, as JSON."""
    params = dict(policy._get_constructor_parameters())
    for k in ("observation_space", "action_space", "lr_schedule"):
        params.pop(k, None)
    if isinstance(policy, ActorCriticPolicy):  # SB3 leaves it out of its list; it changes the module layout
        params["share_features_extractor"] = bool(policy.share_features_extractor)
    return {k: _encode(k, v) for k, v in params.items()}


def _stats_json(vn: VecNormalize) -> dict[str, Any]:
    def rms(r: Any) -> dict[str, Any] | None:
        if r is None:
            return None
        if not isinstance(r, RunningMeanStd):
            raise ValueError("the safe format stores the statistics of a Box observation only (got a dict of them)")
        return {
            "mean": np.asarray(r.mean, dtype=np.float64).ravel().tolist(),
            "var": np.asarray(r.var, dtype=np.float64).ravel().tolist(),
            "shape": list(np.shape(r.mean)),
            "count": float(r.count),
        }

    return {
        "format": STATS_FORMAT,
        "norm_obs": bool(vn.norm_obs),
        "norm_reward": bool(vn.norm_reward),
        "clip_obs": float(vn.clip_obs),
        "clip_reward": float(vn.clip_reward),
        "epsilon": float(vn.epsilon),
        "gamma": float(vn.gamma),
        "obs_rms": rms(vn.obs_rms),
        "ret_rms": rms(getattr(vn, "ret_rms", None)),
        "observation_space": _space_json(vn.observation_space, "observation"),
    }


def _dumps(obj: Any) -> bytes:
    return (json.dumps(obj, indent=2, allow_nan=True) + "\n").encode()


def safe_files(policy: BasePolicy, vecnormalize: VecNormalize | None, stem: str) -> dict[str, bytes]:
    """The safe files of a model, ``{file name: bytes}``, in the order to write them (the record last).

    Args:
        policy: the model's policy (``model.policy``): PPO's or SAC's ``MlpPolicy``, which names the algorithm.
        vecnormalize: its statistics (``model.get_vec_normalize_env()``), or None.
        stem: the model's file name without ``.zip`` (``model``, ``best_model``).

    Raises:
        ValueError: something the safe format cannot describe (a non-Box space, a class outside the allow-list).
    """
    from safetensors.torch import save

    cls = type(policy)
    algos = [a for a, classes in _POLICIES.items() if classes.get(cls.__name__) is cls]
    if not algos:
        raise ValueError(f"the safe format stores PPO's and SAC's MlpPolicy only, not {_qualname(cls)}")
    algo = algos[0]
    # clones: safetensors refuses tensors that share memory, and a state_dict may hold views
    tensors = {k: v.detach().to("cpu").contiguous().clone() for k, v in policy.state_dict().items()}
    weights_name, stats_name, _ = (p.name for p in safe_paths(stem))
    out: dict[str, bytes] = {weights_name: save(tensors)}
    if vecnormalize is not None:
        out[stats_name] = _dumps(_stats_json(vecnormalize))
    import stable_baselines3

    record = {
        "format": FORMAT,
        "algo": algo,
        "policy_class": cls.__name__,
        "observation_space": _space_json(policy.observation_space, "observation"),
        "action_space": _space_json(policy.action_space, "action"),
        "policy_kwargs": _policy_kwargs(policy),
        "normalize": vecnormalize is not None,
        "files": {n: {"bytes": len(b), "sha256": hashlib.sha256(b).hexdigest()} for n, b in out.items()},
        "stable_baselines3": stable_baselines3.__version__,
    }
    out[safe_paths(stem)[2].name] = _dumps(record)
    return out


# --------------------------------------------------------------------------- reading
def _read_json(path: Path) -> dict[str, Any]:
    try:
        data = json.loads(path.read_bytes())
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise ValueError(f"cannot read {path}: {type(exc).__name__}: {exc}") from None
    if not isinstance(data, dict):
        raise ValueError(f"{path} does not hold a JSON object")
    return data


def _space(d: Any, what: str, path: Path) -> spaces.Box:
    try:
        if d["type"] != "Box":
            raise ValueError(f"type {d['type']!r}")
        shape = tuple(int(n) for n in d["shape"])
        dtype = np.dtype(str(d["dtype"]))
        if dtype.kind != "f":
            raise ValueError(f"dtype {dtype}")
        low = np.asarray(d["low"], dtype=np.float64).astype(dtype).reshape(shape)
        high = np.asarray(d["high"], dtype=np.float64).astype(dtype).reshape(shape)
        return spaces.Box(low=low, high=high, shape=shape, dtype=dtype)  # type: ignore[arg-type]
    except (KeyError, TypeError, ValueError) as exc:
        raise ValueError(f"{path}: the {what} space is not a Box the safe format describes ({exc})") from None


def _decode(value: Any, path: Path) -> Any:
    if isinstance(value, dict):
        if set(value) == {"class"}:
            cls = _CLASSES.get(str(value["class"]))
            if cls is None:
                raise ValueError(f"{path} names class {value['class']!r}, not one of the allowed {sorted(_CLASSES)}")
            return cls
        return {k: _decode(v, path) for k, v in value.items()}
    if isinstance(value, list):
        return [_decode(v, path) for v in value]
    return value


def _constant(_: float) -> float:
    return 0.0  # the optimiser's step: unused by a policy that only predicts


def _build(cls: type[BasePolicy], obs: spaces.Box, act: spaces.Box, kwargs: dict[str, Any], path: Path) -> BasePolicy:
    _check_sizes(kwargs.get("net_arch"), path)
    try:
        policy = cls(observation_space=obs, action_space=act, lr_schedule=_constant, **kwargs)  # type: ignore[call-arg]
    except Exception as exc:  # a keyword the class does not take, a bad value
        raise ValueError(f"{path}: cannot build {cls.__name__} from it: {type(exc).__name__}: {exc}") from None
    return policy


def _check_sizes(net_arch: Any, path: Path) -> None:
    """Refuse layer widths no MlpPolicy here has (a crafted record must not allocate the machine's memory)."""
    widths = list(net_arch.values()) if isinstance(net_arch, dict) else [net_arch]
    flat = [w for group in widths for w in (group if isinstance(group, list) else [group]) if w is not None]
    if any(not isinstance(w, int) or isinstance(w, bool) or not 0 < w <= 4096 for w in flat):
        raise ValueError(f"{path}: net_arch {net_arch!r} is not a list of layer widths in 1..4096")


def _load_weights(policy: BasePolicy, state: dict[str, torch.Tensor], source: str) -> None:
    own = policy.state_dict()
    if set(state) != set(own):
        missing, extra = sorted(set(own) - set(state)), sorted(set(state) - set(own))
        raise ValueError(f"{source} does not fit the network: missing {missing[:4]}, unexpected {extra[:4]}")
    for k, v in state.items():
        if not isinstance(v, torch.Tensor) or v.shape != own[k].shape or v.dtype != own[k].dtype:
            got = (tuple(v.shape), v.dtype) if isinstance(v, torch.Tensor) else type(v).__name__
            raise ValueError(f"{source}: {k} is {got}, the network has {(tuple(own[k].shape), own[k].dtype)}")
    policy.load_state_dict(state, strict=True)
    policy.set_training_mode(False)


def read_record(path: Path) -> dict[str, Any]:
    """The record ``<stem>.policy.json``, checked for the fields :func:`read_policy` needs."""
    rec = _read_json(path)
    if rec.get("format") != FORMAT:
        raise ValueError(f"{path} is not an agent record of format {FORMAT!r} (format {rec.get('format')!r})")
    algo = rec.get("algo")
    if algo not in _POLICIES or rec.get("policy_class") not in _POLICIES[algo]:
        raise ValueError(f"{path}: unknown algorithm / policy {algo!r} / {rec.get('policy_class')!r}")
    if not isinstance(rec.get("files"), dict) or not isinstance(rec.get("policy_kwargs"), dict):
        raise ValueError(f"{path} lacks its 'files' or 'policy_kwargs'")
    return rec


def _checked_bytes(path: Path, rec: dict[str, Any], record: Path) -> bytes:
    """A file the record lists, read whole and checked against the record's size and sha256."""
    meta = rec["files"].get(path.name)
    if not isinstance(meta, dict):
        raise ValueError(f"{record} does not list {path.name}")
    try:
        data = path.read_bytes()
    except OSError as exc:
        raise ValueError(f"cannot read {path} (listed in {record}): {exc}") from None
    if len(data) != meta.get("bytes") or hashlib.sha256(data).hexdigest() != meta.get("sha256"):
        raise ValueError(f"{path} is not the file {record} was written with (size or sha256 differ)")
    return data


def read_policy(record: Path, device: str = "cpu") -> tuple[SafePolicy, VecNormalize | None]:
    """The policy and statistics of a model stored in the safe format, from its record ``<stem>.policy.json``.

    Raises:
        ValueError: naming the file: a record that does not parse or names a class outside the allow-list, a
            weights or statistics file that is missing, differs from what the record lists, or does not fit.
    """
    from safetensors.torch import load

    rec = read_record(record)
    weights, stats, _ = safe_paths(record)
    algo = str(rec["algo"])
    cls = _POLICIES[algo][str(rec["policy_class"])]
    obs = _space(rec.get("observation_space"), "observation", record)
    act = _space(rec.get("action_space"), "action", record)
    kwargs = _decode(rec["policy_kwargs"], record)
    blob = _checked_bytes(weights, rec, record)
    try:
        state = load(blob)
    except Exception as exc:  # safetensors raises its own error type for a malformed header
        raise ValueError(f"cannot read {weights}: {type(exc).__name__}: {exc}") from None
    policy = _build(cls, obs, act, kwargs, record)
    _load_weights(policy, state, str(weights))
    vn = None
    if rec.get("normalize"):
        vn = read_stats(stats, _checked_bytes(stats, rec, record))
    return SafePolicy(policy.to(device), algo, weights), vn


#: The policy keywords a zip's plain ``policy_kwargs`` (or a zoo config's) may hold, with a check of each.
_ZIP_KWARGS = {
    "net_arch": lambda v: isinstance(v, (list, dict)),
    "log_std_init": lambda v: isinstance(v, (int, float)) and not isinstance(v, bool),
    "ortho_init": lambda v: isinstance(v, bool),
    "use_sde": lambda v: isinstance(v, bool),
    "squash_output": lambda v: isinstance(v, bool),
    "full_std": lambda v: isinstance(v, bool),
    "use_expln": lambda v: isinstance(v, bool),
    "clip_mean": lambda v: isinstance(v, (int, float)) and not isinstance(v, bool),
    "n_critics": lambda v: isinstance(v, int) and 1 <= v <= 10,
    "share_features_extractor": lambda v: isinstance(v, bool),
    "normalize_images": lambda v: isinstance(v, bool),
    "activation_fn": lambda v: v in _ZOO_NAMES.values(),
    "optimizer_kwargs": lambda v: isinstance(v, dict) and all(isinstance(x, (int, float, bool)) for x in v.values()),
}


def literal_kwargs(text: str, path: Path) -> dict[str, Any]:
    """rl-zoo3's ``policy_kwargs`` text (``"dict(net_arch=[64, 64], activation_fn=nn.ReLU)"``) read as literals.

    rl-zoo3 evaluates that text as Python; here only ``dict(...)`` calls, ``{...}``, lists, tuples, numbers,
    strings, booleans, None and the allowed activation names (``nn.ReLU``, ``th.nn.Tanh``, ...) are read.

    Raises:
        ValueError: naming ``path``: anything else in the text.
    """
    import ast

    def dotted(node: ast.expr) -> str | None:
        if isinstance(node, ast.Name):
            return node.id
        if isinstance(node, ast.Attribute):
            head = dotted(node.value)
            return f"{head}.{node.attr}" if head is not None else None
        return None

    def value(node: ast.expr) -> Any:
        if isinstance(node, ast.Constant) and isinstance(node.value, (int, float, str, bool, type(None))):
            return node.value
        if isinstance(node, ast.UnaryOp) and isinstance(node.op, ast.USub):
            v = value(node.operand)
            if isinstance(v, (int, float)) and not isinstance(v, bool):
                return -v
        if isinstance(node, (ast.List, ast.Tuple)):
            return [value(e) for e in node.elts]
        if isinstance(node, ast.Dict) and all(k is not None for k in node.keys):
            return {value(k): value(v) for k, v in zip(node.keys, node.values, strict=True)}  # type: ignore[arg-type]
        if isinstance(node, ast.Call) and dotted(node.func) == "dict" and not node.args:
            if all(k.arg is not None for k in node.keywords):
                return {k.arg: value(k.value) for k in node.keywords}
        name = dotted(node)
        if name in _ZOO_NAMES:
            return _ZOO_NAMES[name]
        raise ValueError(f"{path}: policy_kwargs holds {ast.unparse(node)!r}, which the safe loader does not read")

    try:
        tree = ast.parse(text.strip(), mode="eval")
    except SyntaxError as exc:
        raise ValueError(f"{path}: policy_kwargs {text!r} is not a Python expression ({exc.msg})") from None
    out = value(tree.body)
    if not isinstance(out, dict):
        raise ValueError(f"{path}: policy_kwargs {text!r} is not a mapping")
    return out


def _zip_json(zp: Path) -> tuple[dict[str, Any], bytes]:
    try:
        with zipfile.ZipFile(zp) as zf:
            data = json.loads(zf.read("data"))
            raw = zf.read("policy.pth")
    except (OSError, zipfile.BadZipFile, KeyError, json.JSONDecodeError, UnicodeDecodeError) as exc:
        raise ValueError(f"{zp} is not a readable stable-baselines3 model file ({type(exc).__name__}: {exc})") from None
    if not isinstance(data, dict):
        raise ValueError(f"{zp}: its data is not a JSON object")
    return data, raw


def read_zip_policy(
    zp: Path,
    algo: str,
    observation_space: spaces.Box,
    action_space: spaces.Box,
    policy_kwargs: dict[str, Any] | None = None,
    device: str = "cpu",
) -> SafePolicy:
    """The policy of an SB3 ``.zip`` without its pickles: ``policy.pth`` read with ``weights_only=True``.

    The network is rebuilt from ``observation_space`` and ``action_space`` (the caller derives them from the
    run's record: env id, features, residual) and from the zip's ``policy_kwargs`` if SB3 stored them as plain
    JSON, else from ``policy_kwargs`` (an rl-zoo3 config's). The zip's cloudpickled fields are never read.

    Raises:
        ValueError: naming the file: unreadable, a ``policy.pth`` that is not plain tensors, keywords that are
            not plain data, weights that do not fit the network.
    """
    major_minor = tuple(int(x) for x in torch.__version__.split("+")[0].split(".")[:2])
    if major_minor < _TORCH_SAFE:  # older torch let a crafted file through weights_only
        raise ValueError(f"{zp}: reading policy.pth safely needs torch >= 2.10 (installed {torch.__version__})")
    data, raw = _zip_json(zp)
    cls = _POLICIES[algo]["ActorCriticPolicy" if algo == "ppo" else "SACPolicy"]
    policy_class = data.get("policy_class")
    init = str(policy_class.get("__init__", "")) if isinstance(policy_class, dict) else ""
    if f"{cls.__name__}.__init__" not in init:
        raise ValueError(f"{zp}: its policy is not {algo.upper()}'s MlpPolicy ({cls.__name__}); {UNSAFE_HINT}")
    kwargs = data.get("policy_kwargs", {})
    if isinstance(kwargs, dict) and ":serialized:" in kwargs:  # cloudpickled by SB3 (it names a class)
        if policy_kwargs is None:
            raise ValueError(f"{zp}: its policy_kwargs are pickled and no config gives them; {UNSAFE_HINT}")
        kwargs = policy_kwargs
    if not isinstance(kwargs, dict):
        raise ValueError(f"{zp}: policy_kwargs {kwargs!r} is not a mapping")
    bad = sorted(k for k, v in kwargs.items() if k not in _ZIP_KWARGS or not _ZIP_KWARGS[k](v))
    if bad:
        raise ValueError(f"{zp}: policy keyword(s) {bad} are not ones the safe loader rebuilds; {UNSAFE_HINT}")
    kwargs = dict(kwargs)
    use_sde = data.get("use_sde", False)
    if not isinstance(use_sde, bool):
        raise ValueError(f"{zp}: use_sde {use_sde!r} is not a boolean")
    kwargs.setdefault("use_sde", use_sde)
    try:
        state = torch.load(io.BytesIO(raw), map_location="cpu", weights_only=True)
    except Exception as exc:  # weights_only refuses any global it does not know: the pickle never runs
        first = str(exc).strip().splitlines()[0] if str(exc).strip() else ""
        why = f"{type(exc).__name__}: {first}"
        raise ValueError(f"cannot read {zp}:policy.pth as plain tensors (weights_only): {why}") from None
    if not isinstance(state, dict):
        raise ValueError(f"{zp}:policy.pth does not hold a state_dict")
    policy = _build(cls, observation_space, action_space, kwargs, zp)
    _load_weights(policy, state, f"{zp}:policy.pth")
    return SafePolicy(policy.to(device), algo, zp)


def read_stats(path: Path, data: bytes | None = None) -> VecNormalize:
    """A frozen VecNormalize (for inference, no env attached) from ``<stem>.vecnormalize.json``.

    Raises:
        ValueError: naming the file: not JSON, another format, or statistics that are not finite arrays of the
            observation's shape (a negative variance too).
    """
    try:
        d = json.loads(data if data is not None else path.read_bytes())
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise ValueError(f"cannot read {path}: {type(exc).__name__}: {exc}") from None
    if not isinstance(d, dict) or d.get("format") != STATS_FORMAT:
        raise ValueError(f"{path} is not VecNormalize statistics of format {STATS_FORMAT!r}")
    obs_space = _space(d.get("observation_space"), "observation", path)

    def rms(r: Any, shape: tuple[int, ...], what: str) -> RunningMeanStd:
        try:
            mean = np.asarray(r["mean"], dtype=np.float64).reshape(shape)
            var = np.asarray(r["var"], dtype=np.float64).reshape(shape)
            count = float(r["count"])
        except (KeyError, TypeError, ValueError) as exc:
            raise ValueError(f"{path}: {what} is not statistics of shape {shape} ({exc})") from None
        if not (np.isfinite(mean).all() and np.isfinite(var).all() and (var >= 0).all() and math.isfinite(count)):
            raise ValueError(f"{path}: {what} holds a non-finite value or a negative variance")
        out = RunningMeanStd(shape=shape)
        out.mean, out.var, out.count = mean, var, count
        return out

    try:
        scalars = {k: float(d[k]) for k in ("clip_obs", "clip_reward", "epsilon", "gamma")}
        norm_obs = d["norm_obs"]
    except (KeyError, TypeError, ValueError) as exc:
        raise ValueError(f"{path}: missing or non-numeric setting ({exc})") from None
    if not isinstance(norm_obs, bool):
        raise ValueError(f"{path}: norm_obs {norm_obs!r} is not a boolean")
    obs_rms = rms(d.get("obs_rms"), obs_space.shape, "obs_rms")
    ret_rms = rms(d["ret_rms"], (), "ret_rms") if d.get("ret_rms") is not None else RunningMeanStd(shape=())
    vn = VecNormalize.__new__(VecNormalize)
    # VecNormalize's own unpickling hook, given plain data: the statistics without an env, as SB3 loads them
    vn.__setstate__(
        {
            "observation_space": obs_space,
            "norm_obs": norm_obs,
            "norm_obs_keys": None,
            "norm_reward": False,
            "training": False,
            "obs_rms": obs_rms,
            "ret_rms": ret_rms,
            "num_envs": 1,
            **scalars,
        }
    )
    return vn
