"""Pilot (issue 11): behaviour cloning (+ DAgger) of the adaptive sampled MPC into the PPO actor, then PPO fine-tuning.

    python -m agents.bc collect --out runs/bc/demo0.npz --n-envs 64 --steps 800 --seed 50000
    python -m agents.bc fit --data runs/bc/demo0.npz --out runs/bc/bc0
    python -m agents.bc collect --out runs/bc/dagger1.npz --policy runs/bc/bc0 --seed 60000   # DAgger labels
    python -m agents.bc fit --data runs/bc/demo0.npz runs/bc/dagger1.npz --out runs/bc/bc1
    python -m agents.bc finetune --init runs/bc/bc1 --out runs/bc/ft1 --timesteps 3000000

Demonstrations come from the env's own domain randomisation (``HydroSpeed-v1`` with its reference
changes and load pulses), env seeds below 100 000 (never the report's or the design plants). The
observations are recorded with the precision features of :mod:`agents.features`, exactly as the PPO
policy sees them (before ``VecNormalize``, whose statistics are fitted from the demonstrations). The
MPC (``adaptive``, ``MPCConfig(overshoot_sq_weight=100)``) labels every visited state; in a DAgger
round the BC policy drives the plant and the MPC runs alongside on the same observation stream (its
identifier learns from the observations, which carry the applied previous action), so its labels are
what it would do in the states the policy reaches.

Every run folder written here loads with ``python -m report.design_eval <folder>`` (``model.zip``,
``model.vecnormalize.pkl``, ``run.json`` with ``"features"``).
"""

from __future__ import annotations

import argparse
import io
import json
import math
import os
import sys
import time
from pathlib import Path
from typing import Any

os.environ.setdefault("NUMBA_NUM_THREADS", "1")  # one core: the MPC's kernels stay serial

import numpy as np
import torch
from stable_baselines3.common.callbacks import BaseCallback, CallbackList

import hydro_gym  # noqa: F401
from agents.checkpoint import atomic_json, atomic_write_bytes
from agents.config import as_dict, config_for
from agents.factory import make_model, make_vec_env, save_agent
from agents.features import FeatureSpec
from agents.schedules import StdSchedule

ENV_ID = "HydroSpeed-v1"
#: The pilot's teacher: baselines/mpc.py as it stood at 113e7bd with overshoot_sq_weight 100 (the
#: later features switched off; same actions bit for bit, checked on 3 plants x 100 steps)
MPC_TUNING: dict[str, Any] = {
    "overshoot_sq_weight": 100.0,
    "fine_band": 0.0,
    "coast_levels": (),
    "posicast_shares": (),
    "peak_overshoot_weight": 0.0,
    "time_weight_floor_s": 0.1,
    "robust_z": 0.0,
    # the defaults changed after the pilot (docs/MPC.md, third round); the teacher keeps its values
    "terminal_weight_steps": 60.0,
    "settled_terminal_weight_steps": 60.0,
    "robust_jump_z": 0.0,
    "robust_box_margin": None,
}
FORBIDDEN_SEEDS = (20_091_000, 20_092_000, 31_000_000, 32_000_000)


def _spec() -> FeatureSpec:
    from hydro_gym.envs.config import TaskConfig, version_kwargs

    return FeatureSpec(dt=TaskConfig.from_kwargs(version_kwargs(ENV_ID)).dt)


def _check_seed(seed: int, n: int) -> None:
    if not (0 <= seed and seed + n <= 100_000):
        raise SystemExit(
            f"bc: training seeds must lie below 100000 (got {seed}..{seed + n}); "
            f"the report/design seeds {FORBIDDEN_SEEDS} stay unseen"
        )


def make_mpc() -> Any:
    from baselines.mpc import MPCConfig, SampledMPC
    from hydro_gym.envs.config import TaskConfig

    return SampledMPC(TaskConfig(), variant="adaptive", tuning=MPCConfig(**MPC_TUNING))


class PolicyActor:
    """A saved BC/PPO run folder as a batched actor on feature observations (N, 11) -> (N, 1).

    The run's policy as :class:`agents.policy.SB3Controller` sees it (its VecNormalize statistics applied),
    without the :class:`agents.features.FeatureController` around it: the observations here already carry
    the features.
    """

    def __init__(self, folder: str | Path) -> None:
        from agents.factory import load_model, load_vecnormalize
        from agents.policy import SB3Controller

        model = Path(folder) / "model.zip"
        self.controller = SB3Controller(load_model(model, algo="ppo"), load_vecnormalize(model))

    def __call__(self, obs11: np.ndarray) -> np.ndarray:
        return self.controller.predict(obs11)[0].reshape(-1, 1)


def collect(
    n_envs: int, steps: int, seed: int, policy: str | None = None, beta: float = 0.0, noise: float = 0.0
) -> dict[str, np.ndarray]:
    """Run ``steps`` steps of ``n_envs`` training-distribution plants; the MPC labels every state.

    ``policy`` None: the MPC drives (demonstrations). Else the BC policy drives (DAgger); with probability
    ``beta`` per episode the MPC drives that episode instead; ``noise``: Gaussian std added to the driver's
    action (exploration around the demonstrated states).
    """
    _check_seed(seed, n_envs)
    spec = _spec()
    venv = make_vec_env(ENV_ID, n_envs, seed, vec="native", features=spec.to_dict())
    actor = PolicyActor(policy) if policy else None
    mpc = make_mpc()
    rng = np.random.default_rng(seed)
    obs: Any = venv.reset()
    start = np.ones(n_envs, dtype=bool)
    mpc_drives = rng.random(n_envs) < beta if actor is not None else np.ones(n_envs, dtype=bool)
    obs_l: list[np.ndarray] = []
    act_l: list[np.ndarray] = []
    app_l: list[np.ndarray] = []
    start_l: list[np.ndarray] = []
    ep_ret = np.zeros(n_envs)
    returns = []
    t0 = time.time()
    for k in range(steps):
        label, _ = mpc.predict(obs[:, :9], episode_start=start)
        label = np.asarray(label, dtype=np.float32).reshape(n_envs, 1)
        act = label.copy()
        if actor is not None:
            pa = actor(obs)
            act = np.where(mpc_drives[:, None], label, pa)
        if noise > 0:
            act = act + noise * rng.standard_normal(act.shape).astype(np.float32)
        act = np.clip(act, -1.0, 1.0)
        obs_l.append(obs.copy())
        act_l.append(label[:, 0])
        app_l.append(act[:, 0])
        start_l.append(start.copy())
        obs, rew, dones, infos = venv.step(act)
        ep_ret += rew
        start = np.asarray(dones, dtype=bool)
        if start.any():
            returns += ep_ret[start].tolist()
            ep_ret[start] = 0.0
            if actor is not None:
                mpc_drives[start] = rng.random(int(start.sum())) < beta
        if (k + 1) % 100 == 0:
            print(
                f"collect: {k + 1}/{steps} steps, {time.time() - t0:.0f} s, "
                f"mean |label - applied| {np.mean(np.abs(np.array(act_l[-100:]) - np.array(app_l[-100:]))):.3f}",
                file=sys.stderr,
                flush=True,
            )
    venv.close()
    return {
        "obs": np.concatenate(obs_l).astype(np.float32),
        "act": np.concatenate(act_l).astype(np.float32),
        "applied": np.concatenate(app_l).astype(np.float32),
        "episode_start": np.concatenate(start_l),
        "returns": np.array(returns),
        "seconds": np.array(time.time() - t0),
    }


def _train_venv(cfg: Any, n_envs: int, seed: int) -> Any:
    """The training env exactly as train.py builds it for PPO on HydroSpeed-v1."""
    return make_vec_env(
        ENV_ID,
        n_envs,
        seed,
        normalize_obs=cfg.normalize_obs,
        normalize_reward=cfg.normalize_reward,
        gamma=cfg.gamma,
        env_kwargs=dict(cfg.env_kwargs),
        itae_weight=cfg.itae_weight,
        vec="native",
        features=_spec().to_dict(),
    )


def _actor_mean(policy: Any, obs_t: torch.Tensor) -> torch.Tensor:
    features = policy.extract_features(obs_t, policy.pi_features_extractor)
    return policy.action_net(policy.mlp_extractor.forward_actor(features))


def _refuse_existing(out: str | Path) -> None:
    """One-line refusal (exit 2) of an output that exists: nothing is overwritten."""
    p = Path(out)
    if p.exists() and (p.is_file() or any(p.iterdir())):
        raise SystemExit(f"bc: --out {p} exists; choose another path (nothing is overwritten)")


def _write_run(out: Path, cfg: Any, extra: dict[str, Any]) -> None:
    run = {
        "algo": "ppo",
        "env_id": ENV_ID,
        "config": as_dict(cfg),
        "normalize_obs": cfg.normalize_obs,
        "normalize_reward": cfg.normalize_reward,
        "features": _spec().to_dict(),
        "residual": None,
        "command": " ".join(["python", "-m", "agents.bc", *sys.argv[1:]]),
        **extra,
    }
    atomic_json(out / "run.json", run)


def fit(
    data: list[str],
    out: Path,
    seed: int = 0,
    epochs: int = 60,
    lr: float = 1e-3,
    batch: int = 512,
    log_std: float = math.log(0.05),
    init: str | None = None,
    net_arch: tuple[int, ...] = (64, 64),
    weight_decay: float = 0.0,
) -> Path:
    """Regress the PPO actor's mean on the MPC labels (MSE); VecNormalize's obs statistics from the data."""
    _refuse_existing(out)
    torch.set_num_threads(1)
    torch.manual_seed(seed)
    for p in data:
        if not Path(p).is_file():
            raise SystemExit(f"bc: --data {p} not found")
    parts = [np.load(p) for p in data]
    obs = np.concatenate([p["obs"] for p in parts])
    act = np.concatenate([p["act"] for p in parts])
    cfg = config_for("ppo", net_arch=tuple(net_arch))
    venv = _train_venv(cfg, 8, seed)  # the wrapper stack of train.py (8 envs: only the spaces and stats matter)
    model = make_model("ppo", venv, seed, cfg)
    vn: Any = model.get_vec_normalize_env()
    if vn is None:
        raise RuntimeError("bc: the PPO config must normalise observations (the actor is fitted on normalised inputs)")
    vn.obs_rms.mean = obs.astype(np.float64).mean(axis=0)
    vn.obs_rms.var = obs.astype(np.float64).var(axis=0)
    vn.obs_rms.count = float(len(obs))
    x = torch.as_tensor(np.asarray(vn.normalize_obs(obs), dtype=np.float32))
    y = torch.as_tensor(act.reshape(-1, 1))
    policy: Any = model.policy
    if init:
        from agents.factory import load_model

        policy.load_state_dict(load_model(Path(init) / "model.zip", algo="ppo").policy.state_dict())
    params = list(policy.mlp_extractor.policy_net.parameters()) + list(policy.action_net.parameters())
    opt = torch.optim.AdamW(params, lr=lr, weight_decay=weight_decay)
    sched = torch.optim.lr_scheduler.CosineAnnealingLR(opt, epochs)
    n = len(x)
    perm_gen = torch.Generator().manual_seed(seed)
    val = torch.randperm(n, generator=perm_gen)[: max(n // 20, 1)]
    mask = torch.ones(n, dtype=torch.bool)
    mask[val] = False
    tr = torch.nonzero(mask).reshape(-1)
    t0 = time.time()
    for ep in range(epochs):
        order = tr[torch.randperm(len(tr), generator=perm_gen)]
        tot = 0.0
        for i in range(0, len(order), batch):
            idx = order[i : i + batch]
            loss = torch.mean((_actor_mean(policy, x[idx]) - y[idx]) ** 2)
            opt.zero_grad()
            loss.backward()
            opt.step()
            tot += float(loss) * len(idx)
        sched.step()
        if ep % 10 == 9 or ep == epochs - 1:
            with torch.no_grad():
                vl = float(torch.mean((_actor_mean(policy, x[val]).clamp(-1, 1) - y[val]) ** 2))
            print(
                f"fit: epoch {ep + 1}/{epochs} train mse {tot / len(tr):.4f} val mse (clipped) {vl:.4f} "
                f"{time.time() - t0:.0f} s",
                file=sys.stderr,
                flush=True,
            )
    with torch.no_grad():
        policy.log_std.fill_(log_std)
    out.mkdir(parents=True, exist_ok=True)
    save_agent(model, out / "model.zip")
    record = {
        "data": data,
        "samples": n,
        "epochs": epochs,
        "lr": lr,
        "log_std": log_std,
        "val_mse": vl,
        "net_arch": list(net_arch),
        "fit_seconds": time.time() - t0,
        "init": init,
        "mpc_tuning": MPC_TUNING,
    }
    _write_run(out, cfg, {"bc": record})
    venv.close()
    print(f"fit: saved {out} ({n} samples)", file=sys.stderr)
    return out


class FreezeActor(BaseCallback):
    """Keep the actor fixed for the first ``steps`` env steps, so the fresh critic learns the BC policy's values."""

    def __init__(self, steps: int) -> None:
        super().__init__()
        self.steps = steps

    def _on_rollout_start(self) -> None:
        frozen = self.num_timesteps < self.steps
        p: Any = self.model.policy
        for m in (p.mlp_extractor.policy_net, p.action_net):
            for q in m.parameters():
                q.requires_grad_(not frozen)

    def _on_step(self) -> bool:
        return True


def finetune(
    init: str,
    out: Path,
    timesteps: int,
    seed: int = 0,
    std0: float = 0.05,
    std1: float = 0.01,
    critic_warmup: int = 500_000,
    lr: float | None = None,
    n_envs: int = 256,
) -> Path:
    """PPO with the shipped recipe (train.py's env stack and config) from the BC weights and obs statistics."""
    from stable_baselines3.common.utils import set_random_seed

    from agents.factory import load_model, load_vecnormalize

    _refuse_existing(out)
    torch.set_num_threads(1)
    torch.use_deterministic_algorithms(True)
    set_random_seed(seed)
    recorded = json.loads((Path(init) / "run.json").read_text())["config"]
    overrides: dict[str, Any] = {"net_arch": tuple(recorded["net_arch"])}  # the BC actor's size
    if lr is not None:
        overrides["learning_rate"] = lr
    cfg = config_for("ppo", **overrides)
    venv = _train_venv(cfg, n_envs, seed)
    model = make_model("ppo", venv, seed, cfg)
    model.policy.load_state_dict(load_model(Path(init) / "model.zip", algo="ppo").policy.state_dict())
    stats: Any = load_vecnormalize(Path(init) / "model.zip")
    venv.obs_rms = stats.obs_rms  # the statistics the actor was fitted with (they keep updating in training)
    cbs = [FreezeActor(critic_warmup), StdSchedule(std0, std1, timesteps)]
    t0 = time.time()
    model.learn(timesteps, callback=CallbackList(cbs))
    wall = time.time() - t0
    out.mkdir(parents=True, exist_ok=True)
    save_agent(model, out / "model.zip")
    _write_run(
        out,
        cfg,
        {
            "finetune": {
                "init": init,
                "timesteps": timesteps,
                "seed": seed,
                "std0": std0,
                "std1": std1,
                "critic_warmup": critic_warmup,
                "seconds": wall,
                "n_envs": n_envs,
            }
        },
    )
    venv.close()
    print(f"finetune: saved {out} after {timesteps} steps in {wall:.0f} s", file=sys.stderr)
    return out


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    sub = ap.add_subparsers(dest="cmd", required=True)
    c = sub.add_parser("collect")
    c.add_argument("--out", required=True)
    c.add_argument("--n-envs", type=int, default=64)
    c.add_argument("--steps", type=int, default=800)
    c.add_argument("--seed", type=int, default=50_000)
    c.add_argument("--policy", default=None, help="run folder of the BC policy that drives (DAgger)")
    c.add_argument("--beta", type=float, default=0.0)
    c.add_argument("--noise", type=float, default=0.0)
    f = sub.add_parser("fit")
    f.add_argument("--data", nargs="+", required=True)
    f.add_argument("--out", required=True)
    f.add_argument("--epochs", type=int, default=60)
    f.add_argument("--lr", type=float, default=1e-3)
    f.add_argument("--seed", type=int, default=0)
    f.add_argument("--init", default=None)
    f.add_argument("--net-arch", type=int, nargs="+", default=[64, 64])
    f.add_argument("--batch", type=int, default=512)
    t = sub.add_parser("finetune")
    t.add_argument("--init", required=True)
    t.add_argument("--out", required=True)
    t.add_argument("--timesteps", type=int, default=3_000_000)
    t.add_argument("--seed", type=int, default=0)
    t.add_argument("--std0", type=float, default=0.05)
    t.add_argument("--std1", type=float, default=0.01)
    t.add_argument("--critic-warmup", type=int, default=500_000)
    t.add_argument("--lr", type=float, default=None)
    a = ap.parse_args(argv)
    torch.set_num_threads(1)
    if a.cmd == "collect":
        if not a.out.endswith(".npz"):
            raise SystemExit(f"bc: --out {a.out} must end in .npz")
        _refuse_existing(a.out)
        d: dict[str, Any] = collect(a.n_envs, a.steps, a.seed, a.policy, a.beta, a.noise)
        Path(a.out).parent.mkdir(parents=True, exist_ok=True)
        buf = io.BytesIO()
        np.savez_compressed(buf, **d)
        atomic_write_bytes(Path(a.out), buf.getvalue())
        print(
            f"collect: {len(d['obs'])} samples in {float(d['seconds']):.0f} s, "
            f"mean episode return {np.mean(d['returns']) if len(d['returns']) else float('nan'):.1f} -> {a.out}",
            file=sys.stderr,
        )
    elif a.cmd == "fit":
        fit(
            a.data,
            Path(a.out),
            seed=a.seed,
            epochs=a.epochs,
            lr=a.lr,
            init=a.init,
            net_arch=tuple(a.net_arch),
            batch=a.batch,
        )
    else:
        finetune(a.init, Path(a.out), a.timesteps, a.seed, a.std0, a.std1, a.critic_warmup, a.lr)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
