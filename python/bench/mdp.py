#!/usr/bin/env python3
"""Times rlforge.mdp against pymdptoolbox 4.0b3 on the same arrays, end to end from numpy.

The model is a random sparse MDP, S states x A actions x K successors per (state, action)
(successors uniform, probabilities normalised uniform weights, rewards R(s, a) standard
normal), generated once with a fixed seed. Both sides start from the same arrays:

* "csr" (one scipy CSR matrix per action, built from the arrays: timed once and reported
  apart, then handed to both sides);
* pymdptoolbox: ``ValueIteration(P, R, gamma, epsilon)`` (constructor with its input check,
  then ``run()``), patched as ``scripts/bench_pymdptoolbox.py --patch`` does so that it runs
  at this size at all: its quadratic ``_boundIter`` is skipped and its row-sum check made
  linear;
* rlforge: ``MDP.from_arrays(P, R, gamma)`` (the direct CSR path: one validation pass in
  Rust, GIL released) then ``value_iteration(epsilon, stopping="span")`` — pymdptoolbox's
  stopping rule, so both run the same number of sweeps — and, for reference, rlforge's
  default sup-norm rule.

Each figure is the best of ``--repeat`` runs (wall time, BLAS and rlforge on one thread).
Usage::

    .venv/bin/python python/bench/mdp.py                  # S = 10^5, A = 4, K = 8
    .venv/bin/python python/bench/mdp.py --states 20000 --repeat 5
"""

from __future__ import annotations

import argparse
import importlib.util
import os
import pathlib
import time

# Single-threaded BLAS, so both sides use one core; must be set before numpy is imported.
for var in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(var, "1")

import numpy as np  # noqa: E402
import scipy.sparse as sp  # noqa: E402

import mdptoolbox.mdp  # noqa: E402
from rlforge.mdp import MDP  # noqa: E402

ROOT = pathlib.Path(__file__).resolve().parents[2]


def load_patch():
    """``patch_pymdptoolbox`` of scripts/bench_pymdptoolbox.py (one copy of the patch)."""
    spec = importlib.util.spec_from_file_location(
        "bench_pymdptoolbox", ROOT / "scripts" / "bench_pymdptoolbox.py"
    )
    mod = importlib.util.module_from_spec(spec)
    assert spec.loader is not None
    spec.loader.exec_module(mod)
    return mod.patch_pymdptoolbox


def random_arrays(S: int, A: int, K: int, seed: int):
    """(next (S, A, K) int32, prob (S, A, K), reward (S, A))."""
    rng = np.random.default_rng(seed)
    nxt = rng.integers(0, S, size=(S, A, K), dtype=np.int32)
    w = rng.random((S, A, K)) + 1e-3
    prob = w / w.sum(axis=2, keepdims=True)
    reward = rng.standard_normal((S, A))
    return nxt, prob, reward


def build_csr(nxt, prob):
    """One scipy CSR matrix per action, straight from the arrays (no copy of the data)."""
    S, A, K = nxt.shape
    indptr = np.arange(0, S * K + 1, K, dtype=np.int32)
    return [
        sp.csr_matrix(
            (np.ascontiguousarray(prob[:, a, :]).ravel(), np.ascontiguousarray(nxt[:, a, :]).ravel(), indptr),
            shape=(S, S),
        )
        for a in range(A)
    ]


def best(fn, repeat):
    """(best wall seconds, last result) of ``repeat`` calls."""
    times, out = [], None
    for _ in range(repeat):
        t0 = time.perf_counter()
        out = fn()
        times.append(time.perf_counter() - t0)
    return min(times), out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--states", type=int, default=100_000)
    ap.add_argument("--actions", type=int, default=4)
    ap.add_argument("--successors", type=int, default=8)
    ap.add_argument("--gamma", type=float, default=0.95)
    ap.add_argument("--epsilon", type=float, default=0.01, help="pymdptoolbox's default")
    ap.add_argument("--seed", type=int, default=42)
    ap.add_argument("--repeat", type=int, default=3, help="best of N")
    args = ap.parse_args()
    S, A, K = args.states, args.actions, args.successors
    gamma, eps = args.gamma, args.epsilon

    nxt, prob, reward = random_arrays(S, A, K, args.seed)
    t_csr, P = best(lambda: build_csr(nxt, prob), args.repeat)

    load_patch()()

    def pymdptoolbox_vi():
        vi = mdptoolbox.mdp.ValueIteration(P, reward, gamma, epsilon=eps, max_iter=1_000_000)
        vi.run()
        return vi

    def rlforge_build():
        return MDP.from_arrays(P, reward, gamma)

    t_py, vi = best(pymdptoolbox_vi, args.repeat)
    t_build, m = best(rlforge_build, args.repeat)
    t_span, span = best(lambda: m.value_iteration(epsilon=eps, stopping="span"), args.repeat)
    t_sup, sup = best(lambda: m.value_iteration(epsilon=eps), args.repeat)
    t_e2e, _ = best(lambda: rlforge_build().value_iteration(epsilon=eps, stopping="span"), args.repeat)

    shift = span.V - np.asarray(vi.V)
    print(
        f"model: S={S} A={A} K={K} gamma={gamma} epsilon={eps} seed={args.seed}; "
        f"best of {args.repeat}, wall seconds, one thread"
    )
    print(f"scipy CSR matrices from the arrays (both sides): {t_csr:.4f} s")
    print()
    print("| side | build | solve | build + solve | sweeps |")
    print("|---|---|---|---|---|")
    print(f"| pymdptoolbox ValueIteration (patched) | (in constructor) | {vi.time:.4f} | {t_py:.4f} | {vi.iter} |")
    print(f"| rlforge from_arrays + value_iteration(stopping=\"span\") | {t_build:.4f} | {t_span:.4f} | {t_e2e:.4f} | {span.iterations} |")
    print(f"| rlforge from_arrays + value_iteration() (sup-norm rule) | {t_build:.4f} | {t_sup:.4f} | {t_build + t_sup:.4f} | {sup.iterations} |")
    print()
    print(f"end to end (span rule, same sweeps): rlforge is {t_py / t_e2e:.1f}x faster than pymdptoolbox")
    print(
        f"same iterate: sweeps {vi.iter} vs {span.iterations}; V_rlforge - V_pymdptoolbox is the constant "
        f"{shift.mean():.6g} (spread {np.ptp(shift):.2e}); policies differ in {int((span.policy != np.asarray(vi.policy)).sum())} states"
    )


if __name__ == "__main__":
    main()
