"""The fit behind olx_policy::nn::gelu's f32 erf: erf(x) ~ x P(x^2) / Q(x^2) on [0, 4], P and Q
of degree 5 in x^2 with Q(0) = 1, by linearized least squares (f Q = x P) reweighted toward the
minimax error (Lawson's iteration). Prints the coefficients and the largest error of the fit in
f64 and evaluated in f32 (Horner, as the Rust code does).

    python3 bench/fit_erf.py        # needs numpy
"""
from math import erf

import numpy as np


def fit(n_p=5, n_q=5, iters=60):
    xs = np.linspace(0.0, 4.0, 20001)
    f = np.array([erf(v) for v in xs])
    z = xs * xs
    w = np.ones_like(xs)
    for _ in range(iters):
        a = np.hstack([
            np.stack([xs * z**k for k in range(n_p + 1)], 1),
            np.stack([-f * z**k for k in range(1, n_q + 1)], 1),
        ])
        sol, *_ = np.linalg.lstsq(a * w[:, None], f * w, rcond=None)
        p, q = sol[: n_p + 1], np.concatenate([[1.0], sol[n_p + 1:]])
        err = xs * np.polyval(p[::-1], z) / np.polyval(q[::-1], z) - f
        w = w * np.abs(err) ** 0.5
        w = np.maximum(w / w.max(), 1e-8)
    x32 = xs.astype(np.float32)
    z32 = x32 * x32
    p32 = np.zeros_like(x32)
    q32 = np.zeros_like(x32)
    for c in p[::-1]:
        p32 = p32 * z32 + np.float32(c)
    for c in q[::-1]:
        q32 = q32 * z32 + np.float32(c)
    y32 = np.minimum(x32 * p32 / q32, np.float32(1.0))
    return p, q, np.abs(err).max(), np.abs(y32.astype(np.float64) - f).max()


if __name__ == "__main__":
    p, q, e64, e32 = fit()
    print("P =", [float(c) for c in p])
    print("Q =", [float(c) for c in q])
    print(f"max |error|: {e64:.3e} in f64, {e32:.3e} evaluated in f32")
