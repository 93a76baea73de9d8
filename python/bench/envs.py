"""Environment throughput from Python, rlforge beside its peers, in one run: prints a
markdown table (and the machine load at the start and the end).

    python python/bench/envs.py [--num-envs 1024] [--repeat 5] [--min-time 0.5]
                                [--peer-python /tmp/benchvenv/bin/python] [--curve]

Measured, each as the best of ``--repeat`` timed runs of at least ``--min-time`` seconds
(steps/s = env steps per wall-clock second, the same pre-drawn random actions for every
implementation):

* ``rlforge.make_vec("CartPole-v1", N)`` stepped with numpy int64 actions (1 and 2
  threads), and what limits it: the same batch stepped through the native call alone and
  with N = 1 (the per-call cost of going from Python to Rust and back);
* Gymnasium 1.4's numpy CartPole (``gymnasium.make_vec(..., vectorization_mode=
  "vector_entry_point")``) and ``gymnasium.vector.SyncVectorEnv`` of ``gymnasium.make``;
* rlox's ``VecEnv`` and EnvPool, if they import here or in ``--peer-python`` (a scratch
  venv: they are not test dependencies); a peer that is missing is reported as such;
* one ``rlforge.make`` env against one ``gymnasium.make`` env, stepped from Python;
* SB3 PPO's training steps/s on ``rlforge.sb3.make_vec_env`` against ``DummyVecEnv`` of
  Gymnasium's envs (zoo's CartPole settings, 8 envs, torch on 1 thread), and with
  ``--curve`` the evaluation return of both every 10k steps up to 50k (3 seeds).
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import time
from typing import Any, Callable, Dict, List, Optional

import numpy as np

ROWS = 64  # pre-drawn action rows, cycled


def load() -> str:
    """The 1, 5 and 15-minute load averages."""
    try:
        return " ".join(f"{x:.2f}" for x in os.getloadavg())
    except OSError:
        return "?"


def best_rate(step: Callable[[int], None], env_steps_per_call: int, repeat: int, min_time: float) -> float:
    """Best env steps/s over ``repeat`` runs of at least ``min_time`` seconds each."""
    for k in range(20):  # warm-up
        step(k)
    best = 0.0
    for _ in range(repeat):
        calls = 0
        t0 = time.perf_counter()
        while True:
            for _ in range(16):
                step(calls)
                calls += 1
            dt = time.perf_counter() - t0
            if dt >= min_time:
                break
        best = max(best, calls * env_steps_per_call / dt)
    return best


def actions(n: int, seed: int = 0) -> np.ndarray:
    return np.random.default_rng(seed).integers(0, 2, size=(ROWS, n), dtype=np.int64)


# ---------------------------------------------------------------- measurements, by name


def bench_rlforge(n: int, repeat: int, min_time: float, threads: int = 1, native: bool = False) -> float:
    import rlforge

    envs = rlforge.make_vec("CartPole-v1", n, threads=threads)
    envs.reset(seed=0)
    a = actions(n)
    step = envs._native.step if native else envs.step
    return best_rate(lambda k: step(a[k % ROWS]), n, repeat, min_time)


def bench_gym_vector_entry_point(n: int, repeat: int, min_time: float) -> float:
    import gymnasium

    envs = gymnasium.make_vec("CartPole-v1", n, vectorization_mode="vector_entry_point")
    envs.reset(seed=0)
    a = actions(n)
    return best_rate(lambda k: envs.step(a[k % ROWS]), n, repeat, min_time)


def bench_gym_sync(n: int, repeat: int, min_time: float) -> float:
    import gymnasium

    envs = gymnasium.vector.SyncVectorEnv([lambda: gymnasium.make("CartPole-v1") for _ in range(n)])
    envs.reset(seed=0)
    a = actions(n)
    return best_rate(lambda k: envs.step(a[k % ROWS]), n, repeat, min_time)


def bench_rlox(n: int, repeat: int, min_time: float) -> float:
    import rlox

    envs = rlox.VecEnv(n, seed=0)
    envs.reset_all()
    rows = [list(map(int, r)) for r in actions(n)] if not _rlox_takes_numpy(envs, n) else actions(n)
    return best_rate(lambda k: envs.step_all(rows[k % ROWS]), n, repeat, min_time)


def _rlox_takes_numpy(envs: Any, n: int) -> bool:
    try:
        envs.step_all(np.zeros(n, dtype=np.int64))
        return True
    except Exception:
        return False


def bench_envpool(n: int, repeat: int, min_time: float) -> float:
    import envpool

    envs = envpool.make("CartPole-v1", env_type="gymnasium", num_envs=n, seed=0)
    envs.reset()
    a = actions(n).astype(np.int32)
    return best_rate(lambda k: envs.step(a[k % ROWS]), n, repeat, min_time)


def bench_single(which: str, repeat: int, min_time: float) -> float:
    import gymnasium

    import rlforge

    env = rlforge.make("CartPole-v1") if which == "rlforge" else gymnasium.make("CartPole-v1")
    env.reset(seed=0)
    acts = [int(x) for x in actions(ROWS)[0]]

    def step(k: int) -> None:
        _, _, te, tr, _ = env.step(acts[k % ROWS])
        if te or tr:
            env.reset()

    return best_rate(step, 1, repeat, min_time)


def ppo(env: Any, seed: int) -> Any:
    from stable_baselines3 import PPO

    return PPO(
        "MlpPolicy",
        env,
        n_steps=32,
        batch_size=256,
        gae_lambda=0.8,
        gamma=0.98,
        n_epochs=20,
        ent_coef=0.0,
        learning_rate=lambda f: f * 1e-3,
        clip_range=lambda f: f * 0.2,
        seed=seed,
        device="cpu",
        verbose=0,
    )


def make_sb3_env(which: str, n: int, seed: int) -> Any:
    if which == "rlforge":
        from rlforge.sb3 import make_vec_env

        return make_vec_env("CartPole-v1", n, seed=seed)
    from stable_baselines3.common.env_util import make_vec_env as sb3_make_vec_env

    return sb3_make_vec_env("CartPole-v1", n, seed=seed)


def bench_sb3(which: str, repeat: int, steps: int = 8192) -> float:
    import torch

    torch.set_num_threads(1)
    best = 0.0
    for r in range(max(1, min(repeat, 3))):
        model = ppo(make_sb3_env(which, 8, r), r)
        t0 = time.perf_counter()
        model.learn(steps)
        best = max(best, steps / (time.perf_counter() - t0))
    return best


def bench_sb3_rollout(which: str, repeat: int, rollouts: int = 64) -> float:
    """SB3 PPO's rollout phase alone (policy forward passes and env steps, no gradient
    epochs): the part of SB3's training that the vector env changes."""
    import torch

    torch.set_num_threads(1)
    best = 0.0
    for r in range(max(1, min(repeat, 3))):
        model = ppo(make_sb3_env(which, 8, r), r)
        _total, callback = model._setup_learn(10**9, None)
        callback.on_training_start(locals(), globals())
        t0 = time.perf_counter()
        for _ in range(rollouts):
            model.collect_rollouts(model.env, callback, model.rollout_buffer,
                                   n_rollout_steps=model.n_steps)
        steps = rollouts * model.n_steps * model.n_envs
        best = max(best, steps / (time.perf_counter() - t0))
    return best


def sb3_curve(which: str, seeds: List[int], every: int = 10_000, total: int = 50_000) -> List[List[float]]:
    """Mean return over 10 deterministic evaluation episodes after every ``every`` steps of
    one ``learn(total)`` run per seed (the linear schedules anneal over ``total``)."""
    import torch
    from stable_baselines3.common.callbacks import BaseCallback
    from stable_baselines3.common.evaluation import evaluate_policy

    torch.set_num_threads(1)

    class Curve(BaseCallback):  # type: ignore[misc]
        def __init__(self, seed: int) -> None:
            super().__init__()
            self.seed, self.next = seed, every
            self.points: List[float] = []

        def _on_step(self) -> bool:
            if self.num_timesteps >= self.next:
                env = make_sb3_env(which, 1, 1000 + self.seed)
                mean, _ = evaluate_policy(self.model, env, n_eval_episodes=10, deterministic=True)
                self.points.append(float(mean))
                self.next += every
            return True

    curves = []
    for seed in seeds:
        cb = Curve(seed)
        ppo(make_sb3_env(which, 8, seed), seed).learn(total, callback=cb)
        curves.append(cb.points)
    return curves


def bench_cli(binary: str, n: int, threads: int, repeat: int) -> Optional[float]:
    """The same batch stepped by the ``rlforge bench-env`` binary (no Python at all): the
    ceiling for make_vec on this machine at this load."""
    cmd = [binary, "bench-env", "CartPole-v1", "--num-envs", str(n), "--threads", str(threads), "--repeat", str(repeat)]
    out = subprocess.run(cmd, capture_output=True, text=True)
    if out.returncode != 0:
        return None
    last = out.stdout.strip().splitlines()[-1]  # "best of R runs: X M steps/s" or one run
    return float(last.split(":")[-1].split("M")[0]) * 1e6


PEERS = {"rlox": bench_rlox, "envpool": bench_envpool}


def peer(name: str, n: int, repeat: int, min_time: float, python: Optional[str]) -> Dict[str, Any]:
    """Runs a peer here if it imports, else under ``python``; returns rate or reason."""
    try:
        __import__(name)
        return {"rate": PEERS[name](n, repeat, min_time), "where": sys.executable}
    except ImportError as e:
        here = f"not importable here ({e})"
    if python is None:
        return {"missing": here}
    cmd = [python, __file__, "--peer", name, "--num-envs", str(n), "--repeat", str(repeat), "--min-time", str(min_time)]
    out = subprocess.run(cmd, capture_output=True, text=True)
    if out.returncode != 0:
        return {"missing": f"{here}; under {python}: {out.stderr.strip().splitlines()[-1:]!r}"}
    return {"rate": json.loads(out.stdout.strip().splitlines()[-1])["rate"], "where": python}


def version(module: str, python: Optional[str] = None) -> str:
    try:
        from importlib.metadata import version as v

        return v(module)
    except Exception:
        return "?"


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--num-envs", type=int, default=1024)
    p.add_argument("--repeat", type=int, default=5)
    p.add_argument("--min-time", type=float, default=0.5)
    p.add_argument("--peer-python", default=None, help="a Python with rlox/envpool installed")
    p.add_argument("--rlforge-bin", default=None, help="the rlforge CLI (default: target/release/rlforge if built)")
    p.add_argument("--curve", action="store_true", help="also SB3 PPO evaluation curves (slow)")
    p.add_argument("--skip-sb3", action="store_true")
    p.add_argument("--peer", default=None, help=argparse.SUPPRESS)
    args = p.parse_args()
    n, R, T = args.num_envs, args.repeat, args.min_time
    if args.peer:  # child process: one peer, JSON out
        print(json.dumps({"rate": PEERS[args.peer](n, R, T)}))
        return

    start_load = load()
    rows: List[List[str]] = []
    results: Dict[str, float] = {}

    def add(key: str, what: str, impl: str, envs: int, rate: Optional[float], note: str = "") -> None:
        if rate is not None:
            results[key] = rate
        shown = f"{rate / 1e6:.2f} M" if rate is not None and rate >= 1e6 else (f"{rate / 1e3:.1f} k" if rate is not None else "—")
        rows.append([what, impl, str(envs), shown, note])
        print(f"# {what} | {impl} | {envs}: {shown} {note}", file=sys.stderr, flush=True)

    import gymnasium

    import rlforge

    vec = f"CartPole-v1, {n} envs, numpy actions"
    add("rl1", vec, f"rlforge {rlforge.__version__} make_vec, 1 thread", n, bench_rlforge(n, R, T))
    add("rl2", vec, "rlforge make_vec, threads=2", n, bench_rlforge(n, R, T, threads=2))
    add("rl1n", vec, "rlforge: the native step alone (no Python method)", n, bench_rlforge(n, R, T, native=True))
    binary = args.rlforge_bin or os.path.join(os.path.dirname(__file__), "..", "..", "target", "release", "rlforge")
    if os.path.exists(binary):
        for t in (1, 2):
            add(f"cli{t}", vec.replace("numpy actions", "pure Rust"), f"`rlforge bench-env --threads {t}` (CartPoleVec, no Python)", n, bench_cli(binary, n, t, R))
    else:
        add("cli1", vec.replace("numpy actions", "pure Rust"), "`rlforge bench-env`", n, None, "skipped: no target/release/rlforge (cargo build --release -p rlforge-cli)")
    add("gym_vec", vec, f"Gymnasium {gymnasium.__version__} vector_entry_point (numpy)", n, bench_gym_vector_entry_point(n, R, T))
    add("gym_sync", vec, "gymnasium.vector.SyncVectorEnv", n, bench_gym_sync(n, R, max(T, 1.0)))
    for name in PEERS:
        r = peer(name, n, R, T, args.peer_python)
        if "rate" in r:
            add(name, vec, f"{name} (in {r['where']})", n, r["rate"])
        else:
            add(name, vec, name, n, None, f"skipped: {r['missing']}")
    calls = bench_rlforge(1, R, T)
    add("rl_call", "CartPole-v1, 1 env in a vector env", "rlforge make_vec (per-call cost)", 1, calls, f"{1e6 / calls:.2f} µs per step call")
    add("single_rl", "CartPole-v1, one env, Python loop", "rlforge.make", 1, bench_single("rlforge", R, T))
    add("single_gym", "CartPole-v1, one env, Python loop", "gymnasium.make", 1, bench_single("gymnasium", R, T))
    if not args.skip_sb3:
        try:
            # Torch's first model in a process runs slower: warm up, then alternate the two
            # sides and keep each one's best.
            bench_sb3("dummy", 1, steps=2048)
            rates: Dict[str, float] = {"rlforge": 0.0, "dummy": 0.0}
            for _ in range(2):
                for which in ("dummy", "rlforge"):
                    rates[which] = max(rates[which], bench_sb3(which, R, steps=16384))
            add("sb3_rl", "SB3 PPO training, CartPole-v1", "rlforge.sb3.make_vec_env", 8, rates["rlforge"])
            add("sb3_dummy", "SB3 PPO training, CartPole-v1", "DummyVecEnv(gymnasium.make)", 8, rates["dummy"])
            add("sb3_roll_rl", "SB3 PPO rollout phase, CartPole-v1", "rlforge.sb3.make_vec_env", 8,
                bench_sb3_rollout("rlforge", R))
            add("sb3_roll_dummy", "SB3 PPO rollout phase, CartPole-v1", "DummyVecEnv(gymnasium.make)", 8,
                bench_sb3_rollout("dummy", R))
        except ImportError as e:
            add("sb3", "SB3 PPO training", "-", 8, None, f"skipped: {e}")

    print(f"\nload average at start: {start_load}; at end: {load()}; {os.cpu_count()} CPUs; "
          f"best of {R} runs of >= {T} s\n")
    print("| workload | implementation | envs | steps/s | note |")
    print("|---|---|---:|---:|---|")
    for r in rows:
        print("| " + " | ".join(r) + " |")
    rl = results["rl1"]
    print()
    for key, label in [("gym_vec", "Gymnasium vector_entry_point"), ("gym_sync", "SyncVectorEnv"), ("rlox", "rlox"), ("envpool", "EnvPool")]:
        if key in results:
            print(f"* make_vec (1 thread) / {label}: {rl / results[key]:.1f}x")
    per_call = 1e6 / results["rl_call"]
    batch = 1e6 * n / rl
    print(f"* a {n}-env step costs {batch:.2f} µs from Python, of which ~{per_call:.2f} µs is the per-call cost "
          f"(1-env step); native call alone: {1e6 * n / results['rl1n']:.2f} µs")
    for t in (1, 2):
        if f"cli{t}" in results:
            mine = results["rl1" if t == 1 else "rl2"]
            print(f"* make_vec from Python / the same batch in pure Rust, {t} thread(s): {mine / results[f'cli{t}']:.2f}")
    print(f"* rlforge.make / gymnasium.make, one env: {results['single_rl'] / results['single_gym']:.1f}x")
    if "sb3_rl" in results and "sb3_dummy" in results:
        print(f"* SB3 PPO steps/s, rlforge adapter / DummyVecEnv: {results['sb3_rl'] / results['sb3_dummy']:.2f}x")
    if "sb3_roll_rl" in results and "sb3_roll_dummy" in results:
        print(f"* SB3 PPO rollout-phase steps/s, rlforge adapter / DummyVecEnv: "
              f"{results['sb3_roll_rl'] / results['sb3_roll_dummy']:.2f}x")
    if args.curve:
        seeds = [0, 1, 2]
        print("\nSB3 PPO (zoo CartPole settings), mean evaluation return (10 episodes) every 10k steps:\n")
        print("| env | seed | 10k | 20k | 30k | 40k | 50k |")
        print("|---|---:|---:|---:|---:|---:|---:|")
        for which in ["rlforge", "dummy"]:
            for seed, c in zip(seeds, sb3_curve(which, seeds)):
                label = "rlforge.sb3" if which == "rlforge" else "DummyVecEnv"
                print(f"| {label} | {seed} | " + " | ".join(f"{x:.0f}" for x in c) + " |")
        print(f"\nload average at the end of the curves: {load()}")


if __name__ == "__main__":
    main()
