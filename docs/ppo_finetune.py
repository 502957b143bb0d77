"""A finished PPO run's last checkpoint trained on for more steps at a fixed exploration std (issue 26's fine-tunes).

    python docs/ppo_finetune.py RUN OUT --steps 4000000 --std 0.01 --lr 1e-4 [--fresh] [--env-kwargs JSON]

The learning rate restarts at ``--lr`` and decays linearly to 0 over ``--steps``. Without ``--fresh`` the training
envs continue the checkpoint's episodes exactly (their task, plants and generators: ``--env-kwargs`` then has no
effect); with it they start fresh episodes of the run's task updated by ``--env-kwargs``, with the checkpoint's
normalisation statistics. The model's own generators are not restored, so two calls differ in their minibatches.
"""

from __future__ import annotations

import argparse
import json
import pickle
import shutil
import time
from pathlib import Path

import torch
from stable_baselines3 import PPO
from stable_baselines3.common.utils import set_random_seed

from agents import checkpoint as ckpt_lib
from agents.factory import save_agent
from agents.schedules import StdSchedule
from agents.spec import AgentSpec


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("run")
    ap.add_argument("out")
    ap.add_argument("--steps", type=int, default=4_000_000)
    ap.add_argument("--std", type=float, default=0.01)
    ap.add_argument("--lr", type=float, default=1e-4)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--fresh", action="store_true", help="fresh episodes of the (updated) task")
    ap.add_argument("--env-kwargs", default=None, help="JSON merged into the run's task (with --fresh)")
    a = ap.parse_args()
    src, out = Path(a.run), Path(a.out)
    out.mkdir(parents=True, exist_ok=False)
    ck = sorted((src / "checkpoints").glob("*_steps"), key=lambda p: int(p.name.split("_")[0]))[-1]
    record = json.loads((src / "agent.json").read_text())
    if a.env_kwargs:
        record["task"] = {**record["task"], **json.loads(a.env_kwargs)}
    (out / "agent.json").write_text(json.dumps(record, indent=2))
    shutil.copy(src / "run.json", out / "run.json")
    spec = AgentSpec.from_dict(record)
    torch.set_num_threads(1)
    torch.use_deterministic_algorithms(True)
    set_random_seed(a.seed)
    venv = spec.vec_env(256, a.seed + 777, "native")
    state = ckpt_lib.load_state(ck)  # a run's own checkpoint
    if a.fresh:
        for w, d in zip(ckpt_lib._chain(venv)[:-1], pickle.loads(state["train_env"]["wrappers"]), strict=True):
            w.__dict__.update(d)  # the normalisation statistics
        model = PPO.load(ck / "model.zip", env=venv, device="cpu")
    else:
        model = ckpt_lib.resume_model(PPO, ck, venv, state)
    start = model.num_timesteps
    p0 = a.steps / (start + a.steps)
    model.lr_schedule = lambda p: a.lr * min(1.0, p / p0)
    t0 = time.time()
    model.learn(a.steps, callback=StdSchedule(a.std, a.std, 1), reset_num_timesteps=False)
    save_agent(model, out / "model.zip")
    print(f"{out}: {model.num_timesteps} steps, {time.time() - t0:.0f} s")


if __name__ == "__main__":
    main()
