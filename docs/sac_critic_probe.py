"""Is a SAC critic flat in the action where the swashplate sticks? (docs/HISTORY.md, "Why SAC stalls").

    python docs/sac_critic_probe.py --trusted RUN [RUN ...]

Runs the run's deterministic policy on 16 plants of its training task (env seeds 777...), finds the episodes
that end stuck (mean |error| over the last 0.5 s above 0.5 rad/s, its standard deviation below 0.05 rad/s),
and prints the critic's min(Q1, Q2)(s, a0 + d) at t = 1.75 s for d = -0.1 ... 0.1 (a0: the policy's action), that is
+-2.4 V; for an agent on the ``hold`` base (an incremental action of scale s) d spans +-0.1 / s, the same volts.
Loads the run's ``model.zip`` with SB3, which unpickles it: only for runs one made, so it refuses to run without
``--trusted`` (the critic is not in the safe format that ``agents.policy.load_agent`` reads).
"""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np
import torch
from stable_baselines3 import SAC

from agents.spec import AgentSpec

STEPS = 400
PROBE_STEP = 350
OFFSETS = np.linspace(-0.1, 0.1, 9)


def probe(run: Path) -> None:
    """Print the critic's values around the policy's action in the stuck episodes of ``run``."""
    spec = AgentSpec.read(run / "agent.json")
    model = SAC.load(run / "model.zip", device="cpu")
    residual = dict(spec.residual or {})
    span = 1.0 / float(residual["scale"]) if residual.get("base") == "hold" else 1.0
    venv = spec.vec_env(16, 777, "native", training=False)
    obs = venv.reset()
    seen, errors, actions = [], [], []
    for _ in range(STEPS):
        a, _ = model.predict(obs, deterministic=True)
        seen.append(obs.copy())
        actions.append(a.copy())
        obs, _, _, infos = venv.step(a)
        errors.append([i["reference"] - i["motor_speed"] for i in infos])
    o_all, e_all, a_all = np.array(seen), np.array(errors), np.array(actions)
    print(run)
    for k in range(o_all.shape[1]):
        tail = e_all[STEPS - 100 : STEPS - 1, k]
        if abs(tail.mean()) <= 0.5 or tail.std() >= 0.05:
            continue
        o = torch.tensor(o_all[PROBE_STEP, k][None], dtype=torch.float32).repeat(len(OFFSETS), 1)
        a0 = float(a_all[PROBE_STEP, k, 0])
        acts = torch.tensor(np.clip(a0 + span * OFFSETS, -1, 1)[:, None], dtype=torch.float32)
        with torch.no_grad():
            q = torch.min(*model.critic(o, acts)).numpy().ravel()
        values = " ".join(f"{x:.1f}" for x in q)
        print(f"  plant {k}: error {tail.mean():+.2f} rad/s, a0 {a0:+.3f}, Q(a0 + d): {values}")
    venv.close()


if __name__ == "__main__":
    args = sys.argv[1:]
    if "--trusted" not in args:
        sys.exit("sac_critic_probe.py: error: SB3 unpickles model.zip; pass --trusted for runs you made yourself")
    torch.set_num_threads(1)
    for arg in (a for a in args if a != "--trusted"):
        probe(Path(arg))
