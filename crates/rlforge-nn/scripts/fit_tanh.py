"""Fits the rational tanh of src/activation.rs: tanh(x) ~ x P(x^2) / Q(x^2), deg P = deg Q = 4
(a [9/8] rational in x), on [0, 9] (the input clamp).

1. Near-minimax fit in f64 by Lawson-weighted linearised least squares.
2. A few-ulp greedy search over the f32-rounded coefficients against the f32 evaluation
   (Horner, then (x * P) / Q, output clamped to [-1, 1]) that the Rust code performs.

    python3 -m venv venv && venv/bin/pip install numpy
    venv/bin/python crates/rlforge-nn/scripts/fit_tanh.py

Prints the coefficients and the maximum absolute error against f64 tanh on a dense grid.
"""
import numpy as np

C = 9.0
NP, NQ = 4, 4
f32 = np.float32


def fit(np_, nq, iters=400):
    x = np.linspace(0, C, 30001)
    t = np.tanh(x)
    s = (x / C) ** 2  # scaled variable in [0, 1] for conditioning
    w = np.ones_like(x) / len(x)
    qprev = np.ones_like(x)
    for _ in range(iters):
        cols = [x * s**k for k in range(np_ + 1)] + [-t * s**k for k in range(1, nq + 1)]
        A = np.stack(cols, 1)
        sw = np.sqrt(w) / qprev
        c, *_ = np.linalg.lstsq(A * sw[:, None], t * sw, rcond=None)
        p = c[: np_ + 1]
        q = np.concatenate([[1.0], c[np_ + 1 :]])
        P = sum(p[k] * s**k for k in range(np_ + 1))
        Q = sum(q[k] * s**k for k in range(nq + 1))
        qprev = Q
        e = x * P / Q - t
        w = w * (np.abs(e) + 1e-30)
        w /= w.sum()
    p = p / C ** (2 * np.arange(np_ + 1))
    q = q / C ** (2 * np.arange(nq + 1))
    return p, q, np.abs(e).max()


def ev(pf, qf, xs):
    x = np.minimum(np.maximum(xs, f32(-C)), f32(C))
    s = x * x
    P = np.full_like(s, pf[-1])
    for c in pf[-2::-1]:
        P = P * s + c
    Q = np.full_like(s, qf[-1])
    for c in qf[-2::-1]:
        Q = Q * s + c
    return np.minimum(np.maximum((x * P) / Q, f32(-1)), f32(1))


p, q, err = fit(NP, NQ)
print(f"f64 fit max abs error {err:.3e}")
pf, qf = p.astype(f32), q.astype(f32)
xs = np.linspace(0, 10, 400_001).astype(f32)
ref = np.tanh(xs.astype(np.float64))
best = np.abs(ev(pf, qf, xs) - ref).max()
for _ in range(6):
    improved = False
    for which in range(len(pf) + len(qf) - 1):
        for d in [-3, -2, -1, 1, 2, 3]:
            P2, Q2 = pf.copy(), qf.copy()
            arr, i = (P2, which) if which < len(pf) else (Q2, which - len(pf) + 1)
            v = arr[i]
            for _ in range(abs(d)):
                v = np.nextafter(v, f32(np.inf) if d > 0 else f32(-np.inf))
            arr[i] = v
            e = np.abs(ev(P2, Q2, xs) - ref).max()
            if e < best:
                best, pf, qf, improved = e, P2, Q2, True
    if not improved:
        break
xd = np.linspace(-12, 12, 24_000_001).astype(f32)
print("f32 evaluation, dense grid: max abs error", np.abs(ev(pf, qf, xd) - np.tanh(xd.astype(np.float64))).max())
print("TANH_P =", [repr(f32(v)) for v in pf])
print("TANH_Q =", [repr(f32(v)) for v in qf])
