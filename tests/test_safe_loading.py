"""Loading an agent unpickles nothing unless trusted=True: the safe format, the zip-only fallback, crafted files.

Every crafted file carries a payload that creates a marker file when it is unpickled. The tests copy shipped
agent folders into tmp_path (converted there to the safe format if the shipped copy predates it), plant the
file, and check that ``load_agent`` never creates the marker and either acts exactly as the clean agent
(a stealthy payload the safe loader never reads) or refuses in one line naming the file. Each payload is
shown to be live: the trusted (unpickling) path, or a plain unpickling, does create the marker.
"""

from __future__ import annotations

import base64
import hashlib
import io
import json
import pickle
import shutil
import subprocess
import sys
import zipfile
from pathlib import Path
from typing import Any

import numpy as np
import pytest
import torch

from agents.convert import convert
from agents.policy import load_agent
from agents.safe import SafePolicy, literal_kwargs, safe_paths
from report import load_controller

ROOT = Path(__file__).resolve().parents[1]
PRETRAINED = ROOT / "agents" / "pretrained"
KINDS = ("ppo_seed0", "sac_seed0", "ppo_residual_trim_seed0")  # features; SAC, no stats; residual base


class Payload:
    """Unpickling it creates ``marker``; with ``then`` (pickle bytes) it then returns that object (stealthy)."""

    def __init__(self, marker: Path, then: bytes | None = None) -> None:
        self.marker, self.then = str(marker), then

    def __reduce__(self) -> Any:
        touch = f"open({self.marker!r}, 'w').close()"
        if self.then is None:
            return (exec, (touch,))
        return (eval, (f"({touch}, __import__('pickle').loads({self.then!r}))[1]",))


def _obs(k: int) -> np.ndarray:
    rng = np.random.default_rng(1000 + k)
    return rng.normal(0.0, 0.3, size=(48, 9)).astype(np.float32)


def _actions(ctrl: Any, steps: int = 3) -> list[np.ndarray]:
    ctrl.reset()
    return [np.asarray(ctrl.predict(_obs(k))[0]) for k in range(steps)]


def _same(a: list[np.ndarray], b: list[np.ndarray]) -> None:
    for x, y in zip(a, b, strict=True):
        np.testing.assert_array_equal(x, y)


def _inner(ctrl: Any) -> Any:
    while not hasattr(ctrl, "model"):
        ctrl = ctrl.policy
    return ctrl.model


def _one_line(exc: pytest.ExceptionInfo[BaseException], *needles: str) -> None:
    msg = str(exc.value)
    assert "\n" not in msg, msg
    for n in needles:
        assert n in msg, (n, msg)


@pytest.fixture(scope="module")
def converted(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Path]:
    """Each kind's shipped folder in the safe format (copied; converted in the copy if the shipped one is old)."""
    out = {}
    for name in KINDS:
        dst = tmp_path_factory.mktemp("shipped") / name
        shutil.copytree(PRETRAINED / name, dst)
        if not safe_paths(dst / "model.zip")[2].is_file():
            convert(dst)
        out[name] = dst
    return out


@pytest.fixture(scope="module")
def reference(converted: dict[str, Path]) -> dict[str, list[np.ndarray]]:
    """The actions of each kind through SB3's own loader and the pickle (today's path) on the clean folder."""
    return {name: _actions(load_agent(PRETRAINED / name, trusted=True)) for name in KINDS}


def _copy(src: Path, tmp_path: Path, drop: tuple[str, ...] = ()) -> Path:
    dst = tmp_path / src.name
    shutil.copytree(src, dst)
    for name in drop:
        (dst / name).unlink(missing_ok=True)
    return dst


SAFE = ("model.safetensors", "model.policy.json", "model.vecnormalize.json")


# --------------------------------------------------------------------------- the same actions as SB3's loader
@pytest.mark.parametrize("name", KINDS)
def test_safe_load_acts_bit_for_bit_as_sb3s(name, converted, reference):
    ctrl = load_agent(converted[name])
    assert ctrl.files.record == converted[name] / "model.policy.json"
    assert isinstance(_inner(ctrl), SafePolicy)
    _same(_actions(ctrl), reference[name])
    assert np.abs(np.concatenate(reference[name])).max() > 0.05  # the actions are not all zero


@pytest.mark.parametrize("name", ["sac_seed0", "ppo_seed0"])
def test_a_zip_only_model_loads_from_policy_pth_as_plain_tensors(name, converted, reference, tmp_path):
    """Without the safe weights: policy.pth (weights_only) in a network rebuilt from run.json's env."""
    folder = _copy(converted[name], tmp_path, drop=("model.safetensors", "model.policy.json"))
    ctrl = load_agent(folder)
    assert ctrl.files.record is None and isinstance(_inner(ctrl), SafePolicy)
    _same(_actions(ctrl), reference[name])


def test_pickled_statistics_alone_are_refused_unless_trusted(converted, reference, tmp_path):
    folder = _copy(converted["ppo_seed0"], tmp_path, drop=SAFE)  # an old-format folder: zip + pickle
    for load in (load_agent, load_controller):
        with pytest.raises(ValueError) as exc:
            load(folder)
        _one_line(exc, str(folder / "model.vecnormalize.pkl"), "trusted=True", "python -m agents.convert")
    _same(_actions(load_controller(folder, trusted=True)), reference["ppo_seed0"])


# --------------------------------------------------------------------------- crafted files
def test_a_crafted_statistics_pickle_never_runs(converted, reference, tmp_path):
    marker = tmp_path / "PWNED"
    clean = (converted["ppo_seed0"] / "model.vecnormalize.pkl").read_bytes()
    stealthy = pickle.dumps(Payload(marker, then=clean))
    # beside the JSON statistics: ignored, the agent acts as before
    folder = _copy(converted["ppo_seed0"], tmp_path / "a")
    (folder / "model.vecnormalize.pkl").write_bytes(stealthy)
    _same(_actions(load_controller(folder)), reference["ppo_seed0"])  # the report's loader
    assert not marker.exists()
    # alone (an old-format folder): refused, naming it
    alone = _copy(folder, tmp_path / "b", drop=SAFE)
    with pytest.raises(ValueError) as exc:
        load_agent(alone)
    _one_line(exc, str(alone / "model.vecnormalize.pkl"), "trusted=True")
    assert not marker.exists()
    # the payload is live: the trusted path runs it, and the agent still loads normally
    _same(_actions(load_agent(alone, trusted=True)), reference["ppo_seed0"])
    assert marker.exists()


def _rewrite_zip(path: Path, **members: bytes) -> None:
    with zipfile.ZipFile(path) as zf:
        old = {n: zf.read(n) for n in zf.namelist()}
    with zipfile.ZipFile(path, "w") as zf:
        for n, data in {**old, **members}.items():
            zf.writestr(n, data)


def _zip_with_extra_key(path: Path, marker: Path) -> None:
    with zipfile.ZipFile(path) as zf:
        data = json.loads(zf.read("data"))
    data["_extra"] = {
        ":type:": "<class 'int'>",
        ":serialized:": base64.b64encode(pickle.dumps(Payload(marker, then=pickle.dumps(0)))).decode(),
    }
    _rewrite_zip(path, data=json.dumps(data).encode())


@pytest.mark.parametrize("name", ["ppo_seed0", "sac_seed0"])
def test_a_cloudpickled_field_in_the_zip_never_runs(name, converted, reference, tmp_path):
    marker = tmp_path / "PWNED"
    folder = _copy(converted[name], tmp_path / "a")
    _zip_with_extra_key(folder / "model.zip", marker)
    _same(_actions(load_controller(folder)), reference[name])  # the safe format: the zip is not opened for weights
    zip_only = _copy(folder, tmp_path / "b", drop=("model.safetensors", "model.policy.json"))
    _same(_actions(load_agent(zip_only)), reference[name])  # policy.pth and the plain fields only
    assert not marker.exists()
    _same(_actions(load_agent(zip_only, trusted=True)), reference[name])  # live: SB3's load runs it, loads normally
    assert marker.exists()


def test_a_malicious_policy_pth_is_refused_without_running(converted, tmp_path):
    marker = tmp_path / "PWNED"
    folder = _copy(converted["sac_seed0"], tmp_path, drop=SAFE)
    buf = io.BytesIO()
    torch.save(Payload(marker), buf)  # torch's own file layout, its data.pkl the payload
    _rewrite_zip(folder / "model.zip", **{"policy.pth": buf.getvalue()})
    with pytest.raises(ValueError) as exc:
        load_agent(folder)
    _one_line(exc, f"{folder / 'model.zip'}:policy.pth", "weights_only")
    assert not marker.exists()
    torch.load(io.BytesIO(buf.getvalue()), weights_only=False)  # live: an unrestricted torch.load runs it
    assert marker.exists()


def _record_lists(folder: Path, name: str) -> None:
    """Make model.policy.json list ``name`` as it now is (so the next check, not the hash, is what trips)."""
    rec_path = folder / "model.policy.json"
    rec = json.loads(rec_path.read_text())
    data = (folder / name).read_bytes()
    rec["files"][name] = {"bytes": len(data), "sha256": hashlib.sha256(data).hexdigest()}
    rec_path.write_text(json.dumps(rec))


def test_safetensors_that_do_not_fit_are_refused(converted, tmp_path):
    from safetensors.torch import load_file, save_file

    folder = _copy(converted["ppo_seed0"], tmp_path)
    weights = folder / "model.safetensors"
    state = load_file(weights)
    key = "mlp_extractor.policy_net.0.weight"
    state[key] = torch.zeros(32, state[key].shape[1])
    save_file(state, weights)
    with pytest.raises(ValueError) as exc:
        load_agent(folder)
    _one_line(exc, str(weights), "sha256")  # not the file the record was written with
    _record_lists(folder, "model.safetensors")
    with pytest.raises(ValueError) as exc:
        load_agent(folder)
    n_in = state[key].shape[1]  # the observation with the agent's features (34 with eight steps of history)
    _one_line(exc, str(weights), key, f"(32, {n_in})", f"(64, {n_in})")
    state.pop(key)
    save_file(state, weights)
    _record_lists(folder, "model.safetensors")
    with pytest.raises(ValueError) as exc:
        load_agent(folder)
    _one_line(exc, str(weights), "missing", key)
    weights.write_bytes(b"\xff" * 64)
    _record_lists(folder, "model.safetensors")
    with pytest.raises(ValueError) as exc:
        load_agent(folder)
    _one_line(exc, str(weights))


@pytest.mark.parametrize("victim", ["run.json", "model.policy.json", "model.vecnormalize.json"])
def test_a_file_that_is_not_json_is_refused_naming_it(victim, converted, tmp_path):
    folder = _copy(converted["ppo_seed0"], tmp_path)
    (folder / victim).write_bytes(pickle.dumps(Payload(tmp_path / "PWNED")))
    if victim == "model.vecnormalize.json":
        _record_lists(folder, victim)
    with pytest.raises(ValueError) as exc:
        load_agent(folder)
    _one_line(exc, str(folder / victim))
    assert not (tmp_path / "PWNED").exists()


def test_a_record_naming_another_class_or_bad_statistics_is_refused(converted, tmp_path):
    folder = _copy(converted["ppo_seed0"], tmp_path)
    rec_path = folder / "model.policy.json"
    rec = json.loads(rec_path.read_text())
    rec["policy_kwargs"]["activation_fn"] = {"class": "os.system"}
    rec_path.write_text(json.dumps(rec))
    with pytest.raises(ValueError) as exc:
        load_agent(folder)
    _one_line(exc, str(rec_path), "'os.system'")
    rec["policy_kwargs"]["activation_fn"] = {"class": "torch.nn.modules.activation.Tanh"}
    rec["policy_kwargs"]["net_arch"] = {"pi": [10**9], "vf": [64]}  # a network that would eat the memory
    rec_path.write_text(json.dumps(rec))
    with pytest.raises(ValueError) as exc:
        load_agent(folder)
    _one_line(exc, str(rec_path), "net_arch")
    folder = _copy(converted["ppo_seed0"], tmp_path / "b")
    stats_path = folder / "model.vecnormalize.json"
    stats = json.loads(stats_path.read_text())
    stats["obs_rms"]["var"][0] = -1.0
    stats_path.write_text(json.dumps(stats))
    _record_lists(folder, "model.vecnormalize.json")
    with pytest.raises(ValueError) as exc:
        load_agent(folder)
    _one_line(exc, str(stats_path), "negative variance")
    stats["obs_rms"]["var"] = stats["obs_rms"]["var"][:3]
    stats_path.write_text(json.dumps(stats))
    _record_lists(folder, "model.vecnormalize.json")
    with pytest.raises(ValueError) as exc:
        load_agent(folder)
    _one_line(exc, str(stats_path), "obs_rms")


# --------------------------------------------------------------------------- rl-zoo3 folders
def _zoo_run(tmp_path: Path, src: Path, config: str, stats: Path | None = None) -> Path:
    run = tmp_path / "logs" / "sac" / "HydroSpeed-v0_1"
    (run / "HydroSpeed-v0").mkdir(parents=True)
    shutil.copy(src / "model.zip", run / "HydroSpeed-v0.zip")
    (run / "HydroSpeed-v0" / "config.yml").write_text(config)
    if stats is not None:
        shutil.copy(stats, run / "HydroSpeed-v0" / "vecnormalize.pkl")
    return run


ZOO_SAC = (
    "!!python/object/apply:collections.OrderedDict\n"
    "- - - n_envs\n    - 1\n"
    "  - - policy\n    - MlpPolicy\n"
    "  - - policy_kwargs\n    - dict(net_arch=[64, 64])\n"
)


#: A plain-observation PPO (the v0 residual agent's policy network, seed 0) with pickled statistics.
PLAIN_PPO = Path(__file__).parent / "fixtures" / "ppo_residual_v0"


def _plain_sac(folder: Path) -> Path:
    """An untrained SAC on HydroSpeed-v0's bare observation (64x64, as ZOO_SAC says), saved as train.py does."""
    from stable_baselines3 import SAC

    import hydro_gym  # noqa: F401  (registers the ids)
    from agents.factory import save_agent

    model = SAC("MlpPolicy", "HydroSpeed-v0", policy_kwargs={"net_arch": [64, 64]}, seed=0, device="cpu")
    folder.mkdir(parents=True)
    save_agent(model, folder / "model.zip")
    return folder


def test_a_zoo_run_without_normalisation_loads_safely(tmp_path):
    pytest.importorskip("yaml")
    plain = _plain_sac(tmp_path / "plain")
    run = _zoo_run(tmp_path, plain, ZOO_SAC)
    ctrl = load_agent(run)
    assert ctrl.files.zoo_config is not None and isinstance(_inner(ctrl), SafePolicy)
    _same(_actions(ctrl), _actions(load_agent(plain, trusted=True)))


def test_a_zoo_run_with_pickled_statistics_is_refused_unless_trusted(tmp_path):
    pytest.importorskip("yaml")
    config = ZOO_SAC + "  - - normalize\n    - true\n"
    run = _zoo_run(tmp_path, PLAIN_PPO, config, PLAIN_PPO / "model.vecnormalize.pkl")
    with pytest.raises(ValueError) as exc:
        load_agent(run)
    _one_line(exc, str(run / "HydroSpeed-v0" / "vecnormalize.pkl"), "trusted=True")
    ref = load_agent(PLAIN_PPO, trusted=True)
    _same(_actions(load_agent(run, trusted=True)), _actions(ref.policy if hasattr(ref, "policy") else ref))


def test_zoo_policy_kwargs_are_read_as_literals_only(tmp_path):
    text = "dict(log_std_init=-0.5, net_arch=dict(pi=[64, 64], vf=[64, 64]), activation_fn=nn.ReLU)"
    assert literal_kwargs(text, tmp_path) == {
        "log_std_init": -0.5, "net_arch": {"pi": [64, 64], "vf": [64, 64]}, "activation_fn": torch.nn.ReLU,
    }  # fmt: skip
    for bad in ("__import__('os').system('true')", "dict(net_arch=open('x'))", "dict(activation_fn=os.system)"):
        with pytest.raises(ValueError, match="policy_kwargs"):
            literal_kwargs(bad, tmp_path)


# --------------------------------------------------------------------------- what the project writes
def test_save_agent_and_checkpoints_write_the_safe_format(tmp_path):
    from agents.checkpoint import CheckpointCallback, is_complete
    from agents.config import config_for
    from agents.factory import make_model, make_vec_env, save_agent

    venv = make_vec_env("HydroSpeed-v0", 2, 0, normalize_obs=True, normalize_reward=True, vec="native")
    model = make_model("ppo", venv, seed=0, config=config_for("ppo", n_steps=8, batch_size=16))
    venv.reset()
    venv.step(np.full((2, 1), 0.3, dtype=np.float32))  # statistics that are not the fresh ones
    path = save_agent(model, tmp_path / "run" / "model.zip")
    for name in SAFE:
        assert (path.parent / name).is_file(), name
    _same(_actions(load_agent(path.parent)), _actions(load_agent(path.parent, trusted=True)))
    assert load_agent(path.parent).vecnormalize.obs_rms.count > 1
    cb = CheckpointCallback(tmp_path / "run" / "checkpoints", 1)
    cb.init_callback(model)
    folder = cb.save()
    assert is_complete(folder) and all((folder / n).is_file() for n in SAFE)
    manifest = json.loads((folder / "checkpoint.json").read_text())["files"]
    assert set(SAFE) <= set(manifest)


# --------------------------------------------------------------------------- the converter
def test_the_converter_writes_refuses_and_forces(converted, reference, tmp_path):
    folder = _copy(converted["ppo_residual_trim_seed0"], tmp_path, drop=SAFE)

    def run(*argv: str) -> subprocess.CompletedProcess[str]:
        return subprocess.run(
            [sys.executable, "-m", "agents.convert", *argv], cwd=ROOT, capture_output=True, text=True, timeout=600
        )

    help_text = run("--help").stdout
    assert "unpickling" in help_text and "only on folders you made" in help_text
    r = run(str(folder))
    assert r.returncode == 0, r.stderr
    assert all((folder / n).is_file() for n in SAFE) and not list(folder.glob(".*.tmp"))
    _same(_actions(load_agent(folder)), reference["ppo_residual_trim_seed0"])
    before = {n: (folder / n).read_bytes() for n in SAFE}
    r = run(str(folder))
    assert r.returncode == 2 and r.stderr.count("\n") == 1
    assert "model.safetensors exists" in r.stderr and "--force" in r.stderr
    assert {n: (folder / n).read_bytes() for n in SAFE} == before  # refused: nothing rewritten
    (folder / "model.safetensors").write_bytes(b"stale")
    r = run(str(folder), "--force")
    assert r.returncode == 0, r.stderr
    assert {n: (folder / n).read_bytes() for n in SAFE} == before  # the same bytes again


def test_the_zip_fallback_refuses_a_torch_with_known_weights_only_bypasses(converted, tmp_path, monkeypatch):
    folder = _copy(converted["sac_seed0"], tmp_path, drop=SAFE)
    monkeypatch.setattr(torch, "__version__", "2.5.1+cpu")
    with pytest.raises(ValueError) as exc:
        load_agent(folder)
    _one_line(exc, str(folder / "model.zip"), "torch >= 2.10", "2.5.1")
    assert isinstance(_inner(load_agent(converted["sac_seed0"])), SafePolicy)  # the safe format needs no torch.load


@pytest.mark.parametrize("name", ["ppo_seed0", "ppo_residual_trim_seed0"])
def test_the_safe_format_needs_no_zip_and_no_pickle(name, converted, reference, tmp_path):
    folder = _copy(converted[name], tmp_path, drop=("model.zip", "model.vecnormalize.pkl"))
    ctrl = load_agent(folder)
    assert ctrl.files.model == folder / "model.policy.json" and ctrl.files.stats is None
    _same(_actions(ctrl), reference[name])


def test_the_converter_makes_ones_own_zoo_run_load_safely(tmp_path):
    pytest.importorskip("yaml")
    config = ZOO_SAC + "  - - normalize\n    - true\n"
    run = _zoo_run(tmp_path, PLAIN_PPO, config, PLAIN_PPO / "model.vecnormalize.pkl")
    written = convert(run)
    assert [p.name for p in written] == [
        "HydroSpeed-v0.safetensors", "HydroSpeed-v0.vecnormalize.json", "HydroSpeed-v0.policy.json",
    ]  # fmt: skip
    ctrl = load_agent(run)
    assert ctrl.files.record == run / "HydroSpeed-v0.policy.json" and isinstance(_inner(ctrl), SafePolicy)
    _same(_actions(ctrl), _actions(load_agent(run, trusted=True)))
