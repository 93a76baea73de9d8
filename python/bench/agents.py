"""Training speed side by side: PPO on CartPole-v1 with the RL Zoo's settings, 100k steps.

Measures, in one run on one machine:
  * ``rlforge train ppo CartPole-v1`` (the CLI; its own reported training time),
  * ``rlforge.PPO("MlpPolicy", "CartPole-v1").learn(100_000)`` from Python,
  * ``rlforge.PPO`` on Gymnasium's own CartPole (a Python env stepped through Python),
  * Stable-Baselines3's PPO (torch at one thread) on ``make_vec_env`` (DummyVecEnv),
  * rlox's ``Trainer("ppo")`` with the same settings,
and prints a markdown table (seconds, env steps per second, ratios to rlforge.PPO).
Peers that are not installed are skipped and named. Not a test: figures depend on the
machine; README's table says where they were measured.

Usage: python python/bench/agents.py [--steps 100000] [--repeat 3] [--rlforge-bin PATH]
"""

from __future__ import annotations

import argparse
import os
import re
import subprocess
import sys
import tempfile
import time
from typing import Callable, Dict, List, Optional, Tuple

REPO = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))

# rl-baselines3-zoo hyperparams/ppo.yml, CartPole-v1 (rlforge's preset is the same).
ZOO = dict(n_envs=8, n_steps=32, batch_size=256, gae_lambda=0.8, gamma=0.98, n_epochs=20,
           ent_coef=0.0, learning_rate=1e-3, clip_range=0.2)


def best_of(repeat: int, run: Callable[[], float]) -> float:
    return min(run() for _ in range(repeat))


def cli(bin_: str, steps: int) -> float:
    with tempfile.TemporaryDirectory() as d:
        out = subprocess.run(
            [bin_, "train", "ppo", "CartPole-v1", "--steps", str(steps), "--quiet",
             "--eval-every", "0", "--out", os.path.join(d, "run")],
            check=True, capture_output=True, text=True,
        ).stdout
    m = re.search(r"steps\s+\d+ in ([0-9.]+) s", out)
    if m is None:
        raise RuntimeError(f"no training time in the CLI's summary:\n{out}")
    return float(m.group(1))


def rlforge_learn(steps: int, env: object = "CartPole-v1", **kw: object) -> float:
    import rlforge

    model = rlforge.PPO("MlpPolicy", env, seed=0, **kw)
    t = time.perf_counter()
    model.learn(steps)
    return time.perf_counter() - t


def sb3(steps: int) -> float:
    import torch
    from stable_baselines3 import PPO
    from stable_baselines3.common.env_util import make_vec_env

    torch.set_num_threads(1)
    z = dict(ZOO)
    env = make_vec_env("CartPole-v1", n_envs=z.pop("n_envs"), seed=0)
    lr, clip = z.pop("learning_rate"), z.pop("clip_range")
    model = PPO("MlpPolicy", env, seed=0, device="cpu", learning_rate=lambda f: f * lr,
                clip_range=lambda f: f * clip, **z)
    t = time.perf_counter()
    model.learn(steps)
    return time.perf_counter() - t


def rlox_trainer(steps: int) -> float:
    import torch
    import rlox

    torch.set_num_threads(1)
    z = dict(ZOO)
    config = dict(n_envs=z["n_envs"], n_steps=z["n_steps"], batch_size=z["batch_size"],
                  gae_lambda=z["gae_lambda"], gamma=z["gamma"], n_epochs=z["n_epochs"],
                  ent_coef=z["ent_coef"], learning_rate=z["learning_rate"],
                  clip_eps=z["clip_range"], anneal_lr=True)
    trainer = rlox.Trainer("ppo", env="CartPole-v1", config=config, seed=0)
    t = time.perf_counter()
    trainer.train(steps)
    return time.perf_counter() - t


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--steps", type=int, default=100_000)
    ap.add_argument("--repeat", type=int, default=3, help="best of this many (rlforge rows)")
    ap.add_argument("--rlforge-bin", default=os.path.join(REPO, "target", "release", "rlforge"))
    args = ap.parse_args()
    n = args.steps
    rows: List[Tuple[str, Optional[float], str]] = []

    def measure(name: str, run: Callable[[], float], repeat: int) -> None:
        try:
            rows.append((name, best_of(repeat, run), ""))
        except ImportError as e:
            rows.append((name, None, f"not installed ({e.name})"))
        print(f"  {name}: {rows[-1][1] if rows[-1][1] is not None else rows[-1][2]}",
              file=sys.stderr, flush=True)

    load = os.getloadavg()[0]
    measure("rlforge.PPO(...).learn (Python)", lambda: rlforge_learn(n), args.repeat)
    if os.path.exists(args.rlforge_bin):
        measure("rlforge train ppo (CLI)", lambda: cli(args.rlforge_bin, n), args.repeat)
    else:
        rows.append(("rlforge train ppo (CLI)", None, f"no binary at {args.rlforge_bin}"))

    def gym_env() -> float:
        import gymnasium

        return rlforge_learn(n, gymnasium.make("CartPole-v1"), num_envs=1, n_steps=256,
                             num_minibatches=1)

    measure("rlforge.PPO on Gymnasium's CartPole (1 Python env)", gym_env, 1)
    measure("Stable-Baselines3 PPO (torch, 1 thread)", lambda: sb3(n), 1)
    measure("rlox Trainer('ppo') (torch, 1 thread)", lambda: rlox_trainer(n), 1)

    ours = rows[0][1]
    print(f"\nPPO, CartPole-v1, RL Zoo settings, {n} env steps; load average {load:.1f}, "
          f"{os.cpu_count()} cores\n")
    print("| trainer | seconds | env steps/s | rlforge.PPO is |")
    print("|---|---:|---:|---:|")
    for name, secs, note in rows:
        if secs is None:
            print(f"| {name} | – | – | {note} |")
            continue
        if name == rows[0][0] or not ours:
            ratio = "—"
        elif name.endswith("(CLI)"):
            ratio = f"takes {ours / secs:.2f}× the CLI's time"
        elif "Python env" in name:
            ratio = "— (other settings: 1 env, n_steps 256)"
        else:
            ratio = f"{secs / ours:.1f}× faster"
        print(f"| {name} | {secs:.2f} | {n / secs:,.0f} | {ratio} |")


if __name__ == "__main__":
    main()
