#!/usr/bin/env python3
"""Times pymdptoolbox's ValueIteration and PolicyIteration on the same random sparse MDP as
rlforge, and (with --rust-bin) rlforge's own solvers, single-threaded.

The model comes from the Rust example `export_random_mdp` (raw .npy arrays):

    cargo run --release -p rlforge-mdp --example export_random_mdp -- /tmp/mdp 100000 4 8 0.95 42
    cargo build --release -p rlforge-mdp --example solve_random_mdp
    python scripts/bench_pymdptoolbox.py /tmp/mdp --rust-bin $CARGO_TARGET_DIR/release/examples/solve_random_mdp

Set up once: python3 -m venv /work/venv-solvers && /work/venv-solvers/bin/pip install pymdptoolbox numpy scipy

Timings ("end to end" starts from the numpy arrays in memory, file loading excluded):
* pymdptoolbox end to end: build one scipy CSR matrix per action + the solver's constructor
  (which, for ValueIteration with gamma < 1, runs `_boundIter`, a loop over all S columns of
  every P[a]) + run();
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


def time_vi(nxt, prob, reward, gamma, eps, fmt):
    t0 = time.perf_counter()
    p = build_p(nxt, prob, fmt)
    t1 = time.perf_counter()
    vi = mdp.ValueIteration(p, reward, gamma, epsilon=eps, max_iter=1_000_000)
    t2 = time.perf_counter()
    vi.run()
    t3 = time.perf_counter()
    return {
        "format": fmt,
        "build_s": t1 - t0,
        "constructor_s": t2 - t1,
        "run_s": vi.time,
        "end_to_end_s": t3 - t0,
        "iterations": vi.iter,
        "v0": vi.V[0],
    }


def time_pi(nxt, prob, reward, gamma, fmt):
    t0 = time.perf_counter()
    p = build_p(nxt, prob, fmt)
    pi = mdp.PolicyIteration(p, reward, gamma, max_iter=1000)
    t1 = time.perf_counter()
    pi.run()
    t2 = time.perf_counter()
    return {
        "format": fmt,
        "setup_s": t1 - t0,
        "run_s": pi.time,
        "end_to_end_s": t2 - t0,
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
    args = ap.parse_args()

    nxt, prob, reward, meta = load(args.dir)
    s, a, k = nxt.shape
    gamma = meta["gamma"]
    methods = args.methods.split(",")
    print(f"model: S={s} A={a} K={k} gamma={gamma} seed={meta['seed']} epsilon={args.epsilon}")
    report = {"model": meta, "epsilon": args.epsilon}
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
        r = rust(args.rust_bin, args.dir, args.epsilon, args.methods)
        report["rlforge"] = r
        print("rlforge:", json.dumps(r))
        print()
        print(f"{'':>6} {'tool':>13} {'iters':>6} {'solve s':>10} {'per iter ms':>12} {'end-to-end s':>13} {'speed-up e2e':>13}")
        for m in methods:
            py = report.get(f"pymdptoolbox_{m}")
            if py is None or m not in r:
                continue
            rs = r[m]
            rs_e2e = r["build_s"] + rs["solve_s"]
            print(f"{m:>6} {'pymdptoolbox':>13} {py['iterations']:>6} {py['run_s']:>10.4f} "
                  f"{1e3 * py['run_s'] / py['iterations']:>12.3f} {py['end_to_end_s']:>13.4f}")
            print(f"{m:>6} {'rlforge':>13} {rs['iterations']:>6} {rs['solve_s']:>10.4f} "
                  f"{1e3 * rs['solve_s'] / rs['iterations']:>12.3f} {rs_e2e:>13.4f} "
                  f"{py['end_to_end_s'] / rs_e2e:>12.1f}x")
            print(f"{m:>6} v0: pymdptoolbox {py['v0']:.6f}, rlforge {rs['v0']:.6f}")
    json.dump(report, sys.stderr)
    sys.stderr.write("\n")


if __name__ == "__main__":
    main()
