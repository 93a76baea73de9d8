#!/usr/bin/env python3
"""Times pymdptoolbox's ValueIteration and PolicyIteration on the same random sparse MDP as
rlforge, and (with --rust-bin) rlforge's own solvers, single-threaded.

The model comes from the Rust example `export_random_mdp` (raw .npy arrays):

    cargo run --release -p rlforge-mdp --example export_random_mdp -- /tmp/mdp 100000 4 8 0.95 42
    cargo build --release -p rlforge-mdp --example solve_random_mdp
    python scripts/bench_pymdptoolbox.py /tmp/mdp --rust-bin $CARGO_TARGET_DIR/release/examples/solve_random_mdp

Set up once: python3 -m venv /work/venv-solvers && /work/venv-solvers/bin/pip install pymdptoolbox numpy scipy

This script times rlforge's Rust example binary; python/bench/mdp.py times the Python package
(rlforge.mdp.MDP.from_arrays on the same scipy matrices pymdptoolbox gets, then the solve)
against pymdptoolbox with the patch below (it imports `patch_pymdptoolbox` from here).

Timings ("end to end" starts from the numpy arrays in memory, file loading excluded):
* pymdptoolbox end to end: build one scipy CSR matrix per action + the solver's constructor
  (input checks and, for ValueIteration with gamma < 1, `_boundIter`, a loop over all S
  columns of every P[a]) + run(); with --patch, two quadratic steps are patched out (see
  patch_pymdptoolbox) — needed above S ~ 10^4;
* pymdptoolbox solve alone: `run()` (its own `time` attribute);
* rlforge end to end: `MdpBuilder` from the same arrays (validation, CSR) + solve;
* rlforge solve alone: the solve call.

Stopping rules differ: pymdptoolbox's VI stops when span(V_k+1 - V_k) < eps (1-g)/g, rlforge's
when max|V_k+1 - V_k| < eps (1-g)/(2g) (Puterman Thm 6.3.1, a stricter test). Both iteration
counts are printed; the comparison per iteration is in the "per iter" column. pymdptoolbox's
PolicyIteration builds a dense S x S matrix per evaluation, so it runs only up to --pi-max-states.
"""

import argparse
import json
import os
import subprocess
import sys
import time

# Single-threaded BLAS, so both sides use one core; must be set before numpy is imported.
for var in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(var, "1")

import numpy as np  # noqa: E402
import scipy.sparse as sp  # noqa: E402
import mdptoolbox.mdp as mdp  # noqa: E402


def load(d):
    nxt = np.load(os.path.join(d, "next.npy"))
    prob = np.load(os.path.join(d, "prob.npy"))
    reward = np.load(os.path.join(d, "reward.npy"))
    with open(os.path.join(d, "meta.json")) as f:
        meta = json.load(f)
    return nxt, prob, reward, meta


def build_p(nxt, prob, fmt):
    s, a, k = nxt.shape
    indptr = np.arange(0, s * k + 1, k, dtype=np.int64)
    mats = []
    for act in range(a):
        m = sp.csr_matrix(
            (prob[:, act, :].ravel(), nxt[:, act, :].ravel().astype(np.int64), indptr),
            shape=(s, s),
        )
        mats.append(m if fmt == "csr" else m.tocsc())
    return mats


def patch_pymdptoolbox():
    """Two patches that only help pymdptoolbox, so large sparse models can be timed at all:
    * ValueIteration._boundIter (a Python loop over all S columns of every P[a], quadratic in S
      for sparse matrices: 9 s at S = 2000, 130 s at S = 10^4) becomes a no-op (max_iter stays
      as passed);
    * util.check's stochasticity test computes `P.sum(axis=1) - ones(S)`, which with a scipy
      sparse P broadcasts an (S, 1) matrix against (S,) into a dense S x S array (75 GiB at
      S = 10^5); it is replaced by the same checks done with 1-D row sums."""
    mdp.ValueIteration._boundIter = lambda self, epsilon: None

    def check(P, R):
        assert len(P) == R.shape[1]
        for m in P:
            assert m.shape[0] == m.shape[1] == R.shape[0], "P[a] must be S x S"
            rows = np.asarray(m.sum(axis=1)).ravel()
            assert np.abs(rows - 1.0).max() <= 10 * np.spacing(np.float64(1)) * m.shape[0]
            data = m.data if sp.issparse(m) else m
            assert (data >= 0).all(), "probabilities must be non-negative"

    mdp._util.check = check


def clocks():
    """(wall, CPU) seconds; on a loaded machine CPU time is the fairer measure."""
    return time.perf_counter(), time.process_time()


def time_vi(nxt, prob, reward, gamma, eps, fmt):
    w0, c0 = clocks()
    p = build_p(nxt, prob, fmt)
    w1, c1 = clocks()
    vi = mdp.ValueIteration(p, reward, gamma, epsilon=eps, max_iter=1_000_000)
    w2, c2 = clocks()
    vi.run()
    w3, c3 = clocks()
    return {
        "format": fmt,
        "build_s": w1 - w0,
        "constructor_s": w2 - w1,
        "run_s": w3 - w2,
        "run_cpu_s": c3 - c2,
        "end_to_end_s": w3 - w0,
        "end_to_end_cpu_s": c3 - c0,
        "iterations": vi.iter,
        "v0": vi.V[0],
    }


def time_pi(nxt, prob, reward, gamma, fmt):
    w0, c0 = clocks()
    p = build_p(nxt, prob, fmt)
    pi = mdp.PolicyIteration(p, reward, gamma, max_iter=1000)
    w1, c1 = clocks()
    pi.run()
    w2, c2 = clocks()
    return {
        "format": fmt,
        "setup_s": w1 - w0,
        "run_s": w2 - w1,
        "run_cpu_s": c2 - c1,
        "end_to_end_s": w2 - w0,
        "end_to_end_cpu_s": c2 - c0,
        "iterations": pi.iter,
        "v0": pi.V[0],
    }


def rust(bin_path, d, eps, methods):
    out = subprocess.run(
        [bin_path, "npy", d, str(eps), "1", methods],
        check=True,
        capture_output=True,
        text=True,
    ).stdout
    return json.loads(out)


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("dir", help="directory written by the export_random_mdp example")
    ap.add_argument("--epsilon", type=float, default=0.01, help="epsilon of both VIs (pymdptoolbox default 0.01)")
    ap.add_argument("--methods", default="vi,pi", help="comma list of vi, pi")
    ap.add_argument("--format", default="csr", choices=["csr", "csc"], help="scipy format of P[a]")
    ap.add_argument("--pi-max-states", type=int, default=5000, help="skip pymdptoolbox PI above this S")
    ap.add_argument("--rust-bin", help="path of the solve_random_mdp example binary")
    ap.add_argument("--rust-methods", default="vi-span,vi,pi",
                    help="rlforge methods (vi-span uses pymdptoolbox's span stopping rule)")
    ap.add_argument("--rust-epsilon", type=float, help="epsilon of rlforge (default --epsilon)")
    ap.add_argument("--patch", action="store_true",
                    help="patch pymdptoolbox so large sparse models run (see patch_pymdptoolbox)")
    args = ap.parse_args()

    nxt, prob, reward, meta = load(args.dir)
    s, a, k = nxt.shape
    gamma = meta["gamma"]
    methods = args.methods.split(",")
    print(f"model: S={s} A={a} K={k} gamma={gamma} seed={meta['seed']} epsilon={args.epsilon}")
    report = {"model": meta, "epsilon": args.epsilon, "patched": args.patch}
    if args.patch:
        patch_pymdptoolbox()
    if "vi" in methods:
        report["pymdptoolbox_vi"] = time_vi(nxt, prob, reward, gamma, args.epsilon, args.format)
        print("pymdptoolbox VI:", json.dumps(report["pymdptoolbox_vi"]))
    if "pi" in methods:
        if s <= args.pi_max_states:
            report["pymdptoolbox_pi"] = time_pi(nxt, prob, reward, gamma, args.format)
            print("pymdptoolbox PI:", json.dumps(report["pymdptoolbox_pi"]))
        else:
            print(f"pymdptoolbox PI skipped: S={s} > --pi-max-states (a dense S x S matrix per evaluation)")
    if args.rust_bin:
        eps = args.rust_epsilon if args.rust_epsilon is not None else args.epsilon
        r = rust(args.rust_bin, args.dir, eps, args.rust_methods)
        report["rlforge"] = r
        print("rlforge:", json.dumps(r))
        print()
        for clock, suffix in (("wall", "s"), ("CPU", "cpu_s")):
            print(f"[{clock} time, seconds]")
            print(f"{'py':>3} {'rlforge':>8} {'iters py/rl':>12} {'solve py':>10} {'solve rl':>10} "
                  f"{'solve x':>8} {'e2e py':>9} {'e2e rl':>9} {'e2e x':>7} {'v0 py':>10} {'v0 rl':>10}")
            for rm in args.rust_methods.split(","):
                pm = rm.split("-")[0]
                py = report.get(f"pymdptoolbox_{pm}")
                if py is None or rm not in r:
                    continue
                rs = r[rm]
                rs_solve = rs[f"solve_{suffix}"]
                rs_e2e = r[f"build_{suffix}"] + rs_solve
                py_run = py[f"run_{suffix}"]
                py_e2e = py[f"end_to_end_{suffix}"]
                # Per-thread CPU clocks tick coarsely for runs of a few ms: 0 means "too short".
                def ratio(a, b):
                    return f"{a / b:>7.1f}x" if b > 0 else f"{'n/a':>8}"
                print(f"{pm:>3} {rm:>8} {py['iterations']:>5}/{rs['iterations']:<6} {py_run:>10.4f} "
                      f"{rs_solve:>10.4f} {ratio(py_run, rs_solve)} "
                      f"{py_e2e:>9.3f} {rs_e2e:>9.4f} {ratio(py_e2e, rs_e2e)} "
                      f"{py['v0']:>10.5f} {rs['v0']:>10.5f}")
    json.dump(report, sys.stderr)
    sys.stderr.write("\n")


if __name__ == "__main__":
    main()
