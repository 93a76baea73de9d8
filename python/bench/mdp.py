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
* rlforge: ``MDP.from_arrays(P, R, gamma)`` (the direct CSR path: one pass in Rust that
  gathers, sorts, validates and sums each row, GIL released) then
  ``value_iteration(epsilon, stopping="span")`` — pymdptoolbox's stopping rule, so both run
  the same number of sweeps — both on one thread (``threads=1``) and on all cores
  (``threads=0``, the default; model and values are bit for bit the same), and, for
  reference, rlforge's default sup-norm rule.

pymdptoolbox (scipy's sparse products) runs on one thread; BLAS is held to one thread too.
Each figure is the best of ``--repeat`` runs, wall time and (in brackets) CPU time of the
process, which counts every thread's work; the load average is printed with the figures.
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
    """(best wall seconds, best CPU seconds, last result) of ``repeat`` calls; on a loaded
    machine CPU time is the fairer measure."""
    wall, cpu, out = [], [], None
    for _ in range(repeat):
        w0, c0 = time.perf_counter(), time.process_time()
        out = fn()
        wall.append(time.perf_counter() - w0)
        cpu.append(time.process_time() - c0)
    return min(wall), min(cpu), out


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
    csr_w, csr_c, P = best(lambda: build_csr(nxt, prob), args.repeat)

    load_patch()()
    py_solve = []

    def pymdptoolbox_vi():
        vi = mdptoolbox.mdp.ValueIteration(P, reward, gamma, epsilon=eps, max_iter=1_000_000)
        vi.run()
        py_solve.append(vi.time)
        return vi

    def rlforge_build(threads):
        return MDP.from_arrays(P, reward, gamma, threads=threads)

    cores = os.cpu_count() or 1
    rows = []
    py_w, py_c, vi = best(pymdptoolbox_vi, args.repeat)
    rows.append(("pymdptoolbox ValueIteration (patched), constructor + run()", 1, None, None, min(py_solve), None, py_w, py_c, vi.iter))
    e2e = {}
    for threads, label in ((1, 1), (0, cores)):
        build_w, build_c, m = best(lambda t=threads: rlforge_build(t), args.repeat)
        span_w, span_c, span = best(lambda t=threads: m.value_iteration(epsilon=eps, stopping="span", threads=t), args.repeat)
        e2e_w, e2e_c, _ = best(
            lambda t=threads: rlforge_build(t).value_iteration(epsilon=eps, stopping="span", threads=t), args.repeat
        )
        e2e[label] = (e2e_w, e2e_c)
        rows.append((f'rlforge MDP.from_arrays(threads={threads}) + value_iteration(stopping="span", threads={threads})', label, build_w, build_c, span_w, span_c, e2e_w, e2e_c, span.iterations))
    sup_w, sup_c, sup = best(lambda: m.value_iteration(epsilon=eps), args.repeat)
    rows.append(("rlforge MDP.from_arrays() + value_iteration() (defaults: all cores, sup-norm rule)", cores, build_w, build_c, sup_w, sup_c, build_w + sup_w, build_c + sup_c, sup.iterations))

    def f(x):
        return "—" if x is None else f"{x:.4f}"

    load = " ".join(f"{x:.2f}" for x in os.getloadavg())
    print(
        f"model: S={S} A={A} K={K} gamma={gamma} epsilon={eps} seed={args.seed}; "
        f"best of {args.repeat}, seconds wall (CPU); {cores} cores, load average {load}"
    )
    print(f"scipy CSR matrices from the arrays (given to both sides, not counted): {csr_w:.4f} ({csr_c:.4f})")
    print()
    print("| side | threads | build | solve | build + solve | sweeps |")
    print("|---|---|---|---|---|---|")
    for name, th, bw, bc, sw, sc, ew, ec, it in rows:
        build = "in the constructor" if bw is None else f"{f(bw)} ({f(bc)})"
        solve = f(sw) if sc is None else f"{f(sw)} ({f(sc)})"
        print(f"| {name} | {th} | {build} | {solve} | {f(ew)} ({f(ec)}) | {it} |")
    print()
    for label, (ew, ec) in e2e.items():
        print(
            f"end to end, same stopping rule and sweeps, rlforge on {label} thread(s): "
            f"pymdptoolbox / rlforge = {py_w / ew:.2f} wall, {py_c / ec:.2f} CPU"
        )
    shift = span.V - np.asarray(vi.V)
    print(
        f"same iterate: sweeps {vi.iter} vs {span.iterations}; V_rlforge - V_pymdptoolbox is the constant "
        f"{shift.mean():.6g} (spread {np.ptp(shift):.2e}); greedy policies differ in "
        f"{int((span.policy != np.asarray(vi.policy)).sum())} states (pymdptoolbox's is greedy for the previous iterate)"
    )


if __name__ == "__main__":
    main()
