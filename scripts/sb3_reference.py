#!/usr/bin/env python3
"""Stable-Baselines3 reference learning curves and throughput for PPO and A2C on CartPole-v1.

Writes crates/rlforge-run/tests/data/sb3/cartpole_curves.json, the peer numbers that
issue 4 compares rlforge against (sample efficiency: median eval curve over 40 seeds, with
the first 5 and 20 also compared on their own; speed: training env-steps/s
and time-to-solve, measured on the same machine, for the first 5 seeds).

Usage
-----
Set up once (any venv with stable-baselines3 2.x, gymnasium 1.x and CPU torch works)::

    python3 -m venv /work/venv-sb3
    /work/venv-sb3/bin/pip install "stable-baselines3>=2,<3" "gymnasium>=1,<2" torch

Run everything (curves for seeds 0-4, throughput for seeds 0-2; roughly 25 minutes of CPU
time on a 2-core x86_64 box, most of it A2C's 5 x 500k steps, and several times that in wall
time when the box is busy with compile jobs), at low priority since the machine is shared::

    nice -n 10 /work/venv-sb3/bin/python scripts/sb3_reference.py

Options: ``--out PATH`` (default: the JSON above), ``--algos ppo a2c``, ``--seeds 0 1 2 3 4``,
``--throughput-seeds 0 1 2``, ``--a2c-throughput-steps 200000``, ``--curve-steps`` and
``--add-seeds`` (below), and ``--timing-only``, which
keeps the curves already in ``--out`` and re-measures only throughput and time-to-solve (the
latter in runs that stop at the first solved evaluation), e.g. once the shared machine is
quieter::

    nice -n 10 /work/venv-sb3/bin/python scripts/sb3_reference.py --timing-only

More seeds are added to an existing file with ``--add-seeds``, which runs only the curve runs
of the new seeds, keeps every stored entry (curves, timing) as it is, and records the
command, date and versions of the addition under ``added_seeds``. Seeds 5-19 were added so::

    nice -n 19 /work/venv-nn/bin/python scripts/sb3_reference.py --add-seeds \
        --algos ppo --seeds 5 6 7 8 9 10 11 12 13 14 15 16 17 18 19
    nice -n 19 /work/venv-nn/bin/python scripts/sb3_reference.py --add-seeds \
        --algos a2c --curve-steps 100000 --seeds 5 6 7 8 9 10 11 12 13 14 15 16 17 18 19

and seeds 20-39 of both (same protocol; about a minute per seed on a quiet box) so::

    nice -n 15 /work/venv-nn/bin/python scripts/sb3_reference.py --add-seeds \
        --algos a2c --curve-steps 100000 --seeds $(seq 20 39)
    nice -n 15 /work/venv-nn/bin/python scripts/sb3_reference.py --add-seeds \
        --algos ppo --seeds $(seq 20 39)

``--curve-steps N`` ends the curve runs after N env steps (``learn(total_timesteps=N)``)
instead of the zoo's n_timesteps. It is refused for an algorithm whose settings contain a
``lin_`` schedule (PPO): SB3 computes ``progress_remaining = 1 - num_timesteps /
total_timesteps``, so a shorter total would anneal lr and clip range faster and change the
run. A2C's zoo entry has a constant learning rate, and nothing else in SB3's A2C reads
total_timesteps (it only bounds the ``while num_timesteps < total_timesteps`` loop, and 1e5
is a multiple of the 40-step rollout), so the first N steps of a 5e5 run and an N-step run
are the same computation; evaluations up to N are unchanged. Each algorithm's entry records
the steps every seed trained for in ``curve_steps``: the 100k-mark comparison needs only 1e5,
which saves 4/5 of A2C's training time. Checked with SB3 2.9.2 / torch 2.15 before adding
seeds 5-19: A2C seed 0 trained to 1e5 (``--worker curve a2c 0 100000``) gave exactly the
evaluation means and stds of the stored 5e5-step run at 10k..100k, and a rerun of PPO seed 0
gave exactly its stored curve, so the added seeds come from the same computation.

Every run is a separate
Python process (so "process start" in time-to-solve really is a fresh interpreter, including
the torch import); the runs are executed one after another, never in parallel.

Hyperparameters
---------------
Exactly rl-baselines3-zoo's ``hyperparams/ppo.yml`` and ``hyperparams/a2c.yml`` entries for
CartPole-v1 (everything else is SB3's default: MlpPolicy 64-64 tanh, separate pi/vf nets,
orthogonal init; A2C uses RMSprop(alpha=0.99, eps=1e-5), lr 7e-4, n_steps 5, gamma 0.99,
gae_lambda 1, vf_coef 0.5, max_grad_norm 0.5, no advantage normalisation)::

    PPO: n_envs 8, n_timesteps 1e5, n_steps 32, batch_size 256, gae_lambda 0.8, gamma 0.98,
         n_epochs 20, ent_coef 0.0, learning_rate lin_0.001, clip_range lin_0.2
    A2C: n_envs 8, n_timesteps 5e5, ent_coef 0.0

``lin_X`` is the zoo's ``linear_schedule``: ``progress_remaining * X`` (progress_remaining
goes 1 -> 0 over ``n_timesteps``). The training env is ``make_vec_env("CartPole-v1",
n_envs=8, seed=seed)`` (a DummyVecEnv, as the zoo builds it) and the model gets ``seed=seed``.
torch runs on the CPU with ``torch.set_num_threads(1)`` (2 threads thrash on this 2-core box).

Evaluation (the EvalCallback equivalent)
----------------------------------------
A callback fires whenever ``model.num_timesteps`` (env steps summed over all 8 envs) crosses
a multiple of 10,000: first at 10k, last at n_timesteps (PPO 100k, A2C 500k) or at
``--curve-steps``. SB3's own
EvalCallback counts ``eval_freq`` in callback calls (= steps / n_envs), which is why it is not
used directly. 10,000 is a multiple of 8, so evaluations happen at exactly 10k, 20k, ...
Like EvalCallback, the callback may fire in the middle of a rollout; the policy is the one
from the last update either way.

Each evaluation plays 20 episodes with ``model.predict(obs, deterministic=True)`` (argmax
action) on 20 separate ``gymnasium.make("CartPole-v1")`` envs (TimeLimit 500 included),
episode j reset with ``seed = 10_000 * (train_seed + 1) + j``, so every evaluation of a run
starts from the same 20 states. The 20 episodes are stepped as one batch (one policy forward
per time step for all unfinished episodes); SB3's evaluate_policy steps a 1-env VecEnv
episode by episode, which is slower, so the time-to-solve recorded here is, if anything,
favourable to SB3. The recorded value is the mean undiscounted return of the 20 episodes;
``solved_at`` is the first eval step whose mean is >= 475 (null if never).

Timing
------
* ``train_steps_per_s`` (one entry per throughput seed, plus the median): a separate run per
  seed without any callback, ``model.learn(total_timesteps)`` wall time only (model
  construction excluded), ``num_timesteps / seconds``. PPO 100k steps, A2C 200k steps.
  ``train_steps_per_s_cpu`` divides by the process CPU time instead (with one torch thread
  this equals wall time on an idle machine; on a shared box it shows what contention took).
  Schedules use the same totals as the curve runs' n_timesteps (lin_ schedules for PPO span
  1e5 either way; A2C's lr is constant).
* ``time_to_solve_s`` (PPO and A2C, one entry per curve seed, null if never solved): from
  process start (the kernel's start time of the worker process, /proc/self/stat) until the
  first evaluation with mean >= 475 has finished, evaluations and start-up (imports, env and
  model construction) included.
* Every timed run records the 1-minute load average before and after (``loadavg_1min``):
  on a 2-core box shared with compile jobs, wall-clock figures taken at a load well above 2
  mostly measure the neighbours; prefer the CPU-time figures then.
* The curve runs also report ``train_steps_per_s_in_curve_runs``: training wall time with the
  evaluation time subtracted, over the whole n_timesteps, as a cross-check.
"""

import argparse
import json
import os
import platform
import statistics
import subprocess
import sys
import tempfile
import time


def _process_start_wall_time():
    """Wall-clock time at which this process was started by the kernel (Linux), else now."""
    try:
        with open("/proc/self/stat") as f:
            stat = f.read()
        # Field 22 (starttime, clock ticks since boot); fields after the ")" of comm.
        fields = stat[stat.rindex(")") + 2 :].split()
        start_ticks = int(fields[19])
        with open("/proc/uptime") as f:
            uptime = float(f.read().split()[0])
        since_start = uptime - start_ticks / os.sysconf("SC_CLK_TCK")
        return time.time() - since_start
    except (OSError, ValueError, IndexError):
        return time.time()


PROCESS_START = _process_start_wall_time()

DEFAULT_OUT = os.path.join(
    os.path.dirname(os.path.dirname(os.path.abspath(__file__))),
    "crates",
    "rlforge-agents",
    "tests",
    "data",
    "sb3",
    "cartpole_curves.json",
)
ENV_ID = "CartPole-v1"
EVAL_EVERY = 10_000
EVAL_EPISODES = 20
SOLVED = 475.0

# rl-baselines3-zoo hyperparams/{ppo,a2c}.yml, CartPole-v1 entries, verbatim.
ZOO = {
    "ppo": {
        "n_envs": 8,
        "n_timesteps": 100_000,
        "policy": "MlpPolicy",
        "n_steps": 32,
        "batch_size": 256,
        "gae_lambda": 0.8,
        "gamma": 0.98,
        "n_epochs": 20,
        "ent_coef": 0.0,
        "learning_rate": "lin_0.001",
        "clip_range": "lin_0.2",
    },
    "a2c": {
        "n_envs": 8,
        "n_timesteps": 500_000,
        "policy": "MlpPolicy",
        "ent_coef": 0.0,
    },
}
THROUGHPUT_STEPS = {"ppo": 100_000, "a2c": 200_000}


def linear_schedule(initial):
    """rl-baselines3-zoo's linear_schedule: lr(progress_remaining) = progress_remaining * initial."""

    def func(progress_remaining):
        return progress_remaining * initial

    return func


def make_model(algo, seed):
    from stable_baselines3 import A2C, PPO
    from stable_baselines3.common.env_util import make_vec_env

    settings = dict(ZOO[algo])
    n_envs = settings.pop("n_envs")
    settings.pop("n_timesteps")
    policy = settings.pop("policy")
    for key, value in list(settings.items()):
        if isinstance(value, str) and value.startswith("lin_"):
            settings[key] = linear_schedule(float(value[len("lin_") :]))
    env = make_vec_env(ENV_ID, n_envs=n_envs, seed=seed)
    cls = {"ppo": PPO, "a2c": A2C}[algo]
    return cls(policy, env, seed=seed, device="cpu", verbose=0, **settings)


def evaluate(model, seed):
    """Mean return of EVAL_EPISODES deterministic episodes, stepped as one batch."""
    import gymnasium as gym
    import numpy as np

    envs = [gym.make(ENV_ID) for _ in range(EVAL_EPISODES)]
    base = 10_000 * (seed + 1)
    obs = np.stack([env.reset(seed=base + j)[0] for j, env in enumerate(envs)])
    returns = np.zeros(EVAL_EPISODES)
    active = list(range(EVAL_EPISODES))
    while active:
        actions, _ = model.predict(obs[active], deterministic=True)
        still = []
        for i, a in zip(active, actions):
            o, r, terminated, truncated, _ = envs[i].step(int(a))
            returns[i] += r
            obs[i] = o
            if not (terminated or truncated):
                still.append(i)
        active = still
    for env in envs:
        env.close()
    return float(returns.mean()), float(returns.std())


def has_schedule(algo):
    """True if a zoo setting of `algo` is a lin_ schedule (depends on total_timesteps)."""
    return any(isinstance(v, str) and v.startswith("lin_") for v in ZOO[algo].values())


def worker_curve(algo, seed, stop_when_solved=False, total=None):
    import torch
    from stable_baselines3.common.callbacks import BaseCallback

    torch.set_num_threads(1)
    model = make_model(algo, seed)
    total = ZOO[algo]["n_timesteps"] if total is None else total
    if total != ZOO[algo]["n_timesteps"] and has_schedule(algo):
        raise ValueError(f"{algo} has a lin_ schedule spanning n_timesteps; cannot stop at {total}")

    class PeriodicEval(BaseCallback):
        def __init__(self):
            super().__init__()
            self.next_eval = EVAL_EVERY
            self.curve = []
            self.eval_time = 0.0
            self.solved_at = None
            self.time_to_solve = None

        def _on_step(self):
            while self.num_timesteps >= self.next_eval and self.next_eval <= total:
                t = time.perf_counter()
                mean, std = evaluate(self.model, seed)
                self.eval_time += time.perf_counter() - t
                self.curve.append([self.next_eval, mean, std])
                if mean >= SOLVED and self.solved_at is None:
                    self.solved_at = self.next_eval
                    self.time_to_solve = time.time() - PROCESS_START
                self.next_eval += EVAL_EVERY
            return not (stop_when_solved and self.solved_at is not None)

    load_before = os.getloadavg()
    callback = PeriodicEval()
    t = time.perf_counter()
    model.learn(total_timesteps=total, callback=callback)
    learn_time = time.perf_counter() - t
    train_time = learn_time - callback.eval_time
    return {
        "curve": [[s, m] for s, m, _ in callback.curve],
        "curve_std": [[s, sd] for s, _, sd in callback.curve],
        "solved_at": callback.solved_at,
        "time_to_solve_s": callback.time_to_solve,
        "num_timesteps": int(model.num_timesteps),
        "curve_steps": total,
        "train_steps_per_s_excl_eval": model.num_timesteps / train_time,
        "eval_time_s": callback.eval_time,
        "torch_threads": torch.get_num_threads(),
        "loadavg_1min": [load_before[0], os.getloadavg()[0]],
    }


def worker_throughput(algo, seed, steps):
    import torch

    torch.set_num_threads(1)
    model = make_model(algo, seed)
    # Same schedule span as the curve runs: SB3 derives progress_remaining from the
    # total_timesteps passed to learn(), so pass the zoo total and stop at `steps`.
    total = ZOO[algo]["n_timesteps"]
    from stable_baselines3.common.callbacks import BaseCallback

    class StopAt(BaseCallback):
        def _on_step(self):
            return self.num_timesteps < steps

    callback = StopAt() if steps < total else None
    load_before = os.getloadavg()
    t, c = time.perf_counter(), time.process_time()
    model.learn(total_timesteps=total if callback else steps, callback=callback)
    seconds, cpu_seconds = time.perf_counter() - t, time.process_time() - c
    return {
        "num_timesteps": int(model.num_timesteps),
        "seconds": seconds,
        "cpu_seconds": cpu_seconds,
        "train_steps_per_s": model.num_timesteps / seconds,
        "train_steps_per_s_cpu": model.num_timesteps / cpu_seconds,
        "torch_threads": torch.get_num_threads(),
        "loadavg_1min": [load_before[0], os.getloadavg()[0]],
    }


def run_worker(args):
    """Run one job in a fresh interpreter (inherits our niceness) and parse its JSON line."""
    cmd = [sys.executable, os.path.abspath(__file__), "--worker", *args]
    out = subprocess.run(cmd, check=True, capture_output=True, text=True)
    return json.loads(out.stdout.strip().splitlines()[-1])


def write_atomic(path, data):
    directory = os.path.dirname(os.path.abspath(path))
    os.makedirs(directory, exist_ok=True)
    fd, tmp = tempfile.mkstemp(dir=directory, prefix=".tmp-", suffix=".json")
    try:
        os.chmod(tmp, 0o644)  # mkstemp creates 0600
        with os.fdopen(fd, "w") as f:
            json.dump(data, f, indent=1)
            f.write("\n")
            f.flush()
            os.fsync(f.fileno())
        os.replace(tmp, path)
    except BaseException:
        if os.path.exists(tmp):
            os.unlink(tmp)
        raise
    dfd = os.open(directory, os.O_RDONLY)
    try:
        os.fsync(dfd)
    finally:
        os.close(dfd)


def median_or_none(values):
    """Median with None (never solved) counted as +infinity; None if the median is infinite."""
    m = statistics.median(float("inf") if v is None else v for v in values) if values else None
    return None if m is None or m == float("inf") else m


def curve_steps_of(entry):
    """Steps each stored seed's curve run trained for (the zoo total unless recorded)."""
    default = entry["settings"]["n_timesteps"]
    return {str(s): entry.get("curve_steps", {}).get(str(s), default) for s in entry["seeds"]}


def add_seeds(args, previous, command, now):
    """Add the curve runs of new seeds to the stored entries, changing nothing stored."""
    import gymnasium
    import stable_baselines3
    import torch

    versions = {
        "sb3_version": stable_baselines3.__version__,
        "torch_version": torch.__version__,
        "gymnasium_version": gymnasium.__version__,
    }
    for key, value in versions.items():
        if previous.get(key) != value:
            sys.exit(f"--add-seeds: {key} is {value}, the stored runs used {previous.get(key)}")
    data = dict(previous)
    for algo in args.algos:
        if algo not in previous:
            sys.exit(f"--add-seeds: {args.out} has no {algo} entry to add to")
        entry = dict(previous[algo])
        have = set(entry["seeds"])
        clash = sorted(set(args.seeds) & have)
        if clash:
            sys.exit(f"--add-seeds: {algo} seeds {clash} are stored already")
        total = args.curve_steps or ZOO[algo]["n_timesteps"]
        # Timing lists (time_to_solve_s, *_in_curve_runs, ...) stay those of the first seeds.
        entry.setdefault("timing_seeds", list(entry["seeds"]))
        steps = curve_steps_of(entry)
        curves, curves_std = dict(entry["curves"]), dict(entry["curves_std"])
        solved = dict(entry["solved_at"])
        for seed in args.seeds:
            r = run_worker(["curve", algo, str(seed), str(total)])
            curves[str(seed)] = r["curve"]
            curves_std[str(seed)] = r["curve_std"]
            solved[str(seed)] = r["solved_at"]
            steps[str(seed)] = r["curve_steps"]
            print(
                f"{algo} seed {seed}: solved_at={r['solved_at']} final={r['curve'][-1]} "
                f"steps={r['num_timesteps']}",
                file=sys.stderr,
                flush=True,
            )
        seeds = sorted(have | set(args.seeds))
        solved_steps = sorted(s for s in solved.values() if s is not None)
        entry.update(
            {
                "seeds": seeds,
                "curves": {str(s): curves[str(s)] for s in seeds},
                "curves_std": {str(s): curves_std[str(s)] for s in seeds},
                "curve_steps": {str(s): steps[str(s)] for s in seeds},
                "solved_at": {str(s): solved[str(s)] for s in seeds},
                "solved_at_median": median_or_none(list(solved.values())),
                "solved_at_range": [solved_steps[0], solved_steps[-1]] if solved_steps else None,
                "solved_count": len(solved_steps),
                "added_seeds": entry.get("added_seeds", [])
                + [
                    {
                        "seeds": list(args.seeds),
                        "curve_steps": total,
                        "command": command,
                        "date": now,
                        **versions,
                        "python_version": platform.python_version(),
                    }
                ],
            }
        )
        if total != ZOO[algo]["n_timesteps"]:
            entry["curve_steps_note"] = (
                f"seeds with curve_steps {total} trained with learn(total_timesteps={total}) "
                f"instead of n_timesteps {ZOO[algo]['n_timesteps']}: {algo}'s learning rate is "
                "constant (no lin_ schedule) and nothing else in SB3 reads total_timesteps, so "
                "their curves up to that step are those of a full-length run; solved_at is "
                "null for them if unsolved by then"
            )
        data[algo] = entry
        # Save after each algorithm, so a later failure keeps the finished runs.
        write_atomic(args.out, data)
    print(f"wrote {args.out}", file=sys.stderr)


def main():
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--out", default=DEFAULT_OUT)
    parser.add_argument("--algos", nargs="+", default=["ppo", "a2c"], choices=["ppo", "a2c"])
    parser.add_argument("--seeds", nargs="+", type=int, default=[0, 1, 2, 3, 4])
    parser.add_argument("--throughput-seeds", nargs="+", type=int, default=[0, 1, 2])
    parser.add_argument("--a2c-throughput-steps", type=int, default=THROUGHPUT_STEPS["a2c"])
    parser.add_argument(
        "--timing-only",
        action="store_true",
        help="re-measure only throughput and time-to-solve (e.g. on a quieter machine), "
        "keeping the curves already in --out",
    )
    parser.add_argument(
        "--curve-steps",
        type=int,
        help="train the curve runs for this many env steps instead of the zoo's n_timesteps "
        "(only for algorithms without lin_ schedules, i.e. A2C)",
    )
    parser.add_argument(
        "--add-seeds",
        action="store_true",
        help="run only the curve runs of --seeds (none of them stored yet) and add them to "
        "the entries in --out, keeping everything stored; no timing runs",
    )
    parser.add_argument("--worker", nargs="+", help=argparse.SUPPRESS)
    args = parser.parse_args()

    if args.worker:
        kind, algo, seed = args.worker[0], args.worker[1], int(args.worker[2])
        if kind == "curve":
            total = int(args.worker[3]) if len(args.worker) > 3 else None
            result = worker_curve(algo, seed, total=total)
        elif kind == "solve":
            result = worker_curve(algo, seed, stop_when_solved=True)
        else:
            result = worker_throughput(algo, seed, int(args.worker[3]))
        print(json.dumps(result))
        return

    import gymnasium
    import stable_baselines3
    import torch

    throughput_steps = dict(THROUGHPUT_STEPS, a2c=args.a2c_throughput_steps)
    machine = (
        subprocess.run(["uname", "-m"], capture_output=True, text=True).stdout.strip()
        + " "
        + subprocess.run(["nproc"], capture_output=True, text=True).stdout.strip()
    )
    command = f"nice -n {os.nice(0)} python scripts/sb3_reference.py " + " ".join(sys.argv[1:])
    now = time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime())
    previous = {}
    if os.path.exists(args.out):
        with open(args.out) as f:
            previous = json.load(f)
    elif args.timing_only or args.add_seeds:
        parser.error(f"--timing-only and --add-seeds need an existing {args.out}")
    if args.timing_only and (args.add_seeds or args.curve_steps is not None):
        parser.error("--timing-only runs no curves; drop --add-seeds and --curve-steps")
    if args.curve_steps is not None:
        for algo in args.algos:
            if has_schedule(algo) and args.curve_steps != ZOO[algo]["n_timesteps"]:
                parser.error(
                    f"--curve-steps {args.curve_steps}: {algo}'s lin_ schedules span "
                    f"n_timesteps = {ZOO[algo]['n_timesteps']}, so its runs cannot be shortened"
                )
            if args.curve_steps % EVAL_EVERY != 0 or args.curve_steps <= 0:
                parser.error(
                    f"--curve-steps {args.curve_steps}: expected a positive multiple of {EVAL_EVERY}"
                )
    if args.add_seeds:
        add_seeds(args, previous, command, now)
        return
    data = {
        "sb3_version": stable_baselines3.__version__,
        "torch_version": torch.__version__,
        "gymnasium_version": gymnasium.__version__,
        "python_version": platform.python_version(),
        "machine": machine,
        "date": now,
        "torch_num_threads": 1,
        "eval": {
            "episodes": EVAL_EPISODES,
            "deterministic": True,
            "env": ENV_ID,
            "episode_seeds": "10000 * (train_seed + 1) + j, j = 0..19, same at every eval",
            "solved_threshold": SOLVED,
        },
    }
    for algo in ("ppo", "a2c"):
        if algo in previous and (algo not in args.algos or args.timing_only):
            data[algo] = previous[algo]

    for algo in args.algos:
        out = data.get(algo, {})
        if not args.timing_only:
            curves, curve_std, solved, tts, in_run_sps, eval_s, loads = {}, {}, {}, [], [], [], []
            steps = {}
            total = args.curve_steps or ZOO[algo]["n_timesteps"]
            for seed in args.seeds:
                r = run_worker(["curve", algo, str(seed), str(total)])
                curves[str(seed)] = r["curve"]
                steps[str(seed)] = r["curve_steps"]
                curve_std[str(seed)] = r["curve_std"]
                solved[str(seed)] = r["solved_at"]
                tts.append(r["time_to_solve_s"])
                in_run_sps.append(r["train_steps_per_s_excl_eval"])
                eval_s.append(r["eval_time_s"])
                loads.append(r["loadavg_1min"])
                print(
                    f"{algo} seed {seed}: solved_at={r['solved_at']} "
                    f"time_to_solve={r['time_to_solve_s']} "
                    f"steps/s(excl eval)={r['train_steps_per_s_excl_eval']:.0f} "
                    f"final={r['curve'][-1]}",
                    file=sys.stderr,
                    flush=True,
                )
            steps_sorted = sorted(s for s in solved.values() if s is not None)
            out = {
                "settings": ZOO[algo],
                "eval_every": EVAL_EVERY,
                "seeds": args.seeds,
                "curves_command": command,
                "curves_date": now,
                "curves": curves,
                "curves_std": curve_std,
                "curve_steps": steps,
                "solved_at": solved,
                "solved_at_median": median_or_none(list(solved.values())),
                "solved_at_range": [steps_sorted[0], steps_sorted[-1]] if steps_sorted else None,
                "solved_count": len(steps_sorted),
                "time_to_solve_s": tts,
                "time_to_solve_s_median": median_or_none(tts),
                "time_to_solve_loadavg_1min": loads,
                "train_steps_per_s_in_curve_runs": in_run_sps,
                "eval_time_s_in_curve_runs": eval_s,
            }
        else:
            # Time-to-solve again, in runs that stop at the first solved evaluation.
            tts, loads = [], []
            for seed in out.get("timing_seeds", out["seeds"]):
                r = run_worker(["solve", algo, str(seed)])
                if r["solved_at"] != out["solved_at"][str(seed)]:
                    print(
                        f"warning: {algo} seed {seed} solved at {r['solved_at']}, curve run "
                        f"at {out['solved_at'][str(seed)]} (nondeterminism?)",
                        file=sys.stderr,
                    )
                tts.append(r["time_to_solve_s"])
                loads.append(r["loadavg_1min"])
                print(f"{algo} solve seed {seed}: {r['time_to_solve_s']}", file=sys.stderr)
            out["time_to_solve_s"] = tts
            out["time_to_solve_s_median"] = median_or_none(tts)
            out["time_to_solve_loadavg_1min"] = loads
        sps, sps_runs = [], []
        for seed in args.throughput_seeds:
            r = run_worker(["throughput", algo, str(seed), str(throughput_steps[algo])])
            sps.append(r["train_steps_per_s"])
            sps_runs.append(r)
            print(f"{algo} throughput seed {seed}: {r}", file=sys.stderr, flush=True)
        cpu = [r["train_steps_per_s_cpu"] for r in sps_runs]
        out.update(
            {
                "timing_command": command,
                "timing_date": now,
                "throughput_seeds": args.throughput_seeds,
                "throughput_steps": throughput_steps[algo],
                "train_steps_per_s": sps,
                "train_steps_per_s_median": median_or_none(sps),
                "train_steps_per_s_cpu": cpu,
                "train_steps_per_s_cpu_median": median_or_none(cpu),
                "throughput_runs": sps_runs,
            }
        )
        data[algo] = out
    write_atomic(args.out, data)
    print(f"wrote {args.out}", file=sys.stderr)


if __name__ == "__main__":
    main()
