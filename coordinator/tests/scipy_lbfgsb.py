#!/usr/bin/env python3
"""Reference runs of scipy.optimize.minimize(method="L-BFGS-B") for tests/lbfgsb_scipy.rs.

Prints one JSON object on stdout: {"scipy": version, "numpy": version, "cases": [...]},
each case with x, fun, jac, nfev, njev, nit, status, message and the
sequence of points the objective was called at. Floats are given as IEEE-754 bit patterns
(unsigned 64-bit integers) so that the Rust side can compare bit for bit and NaN/inf
survive JSON.

The objectives and their gradients are written with explicit scalar loops over Python
floats (no NumPy reductions) and math.sin/math.cos, so that the Rust test evaluates
exactly the same floating-point expressions in the same order. Keep the two files in
sync: the case names are the contract.

Exit status 3 (with a message on stderr) when NumPy or SciPy is missing.
"""

import json
import math
import struct
import sys

try:
    import numpy as np
    import scipy
    from scipy.optimize import minimize
except ImportError as exc:  # pragma: no cover - environment check
    sys.stderr.write(
        f"scipy_lbfgsb.py: cannot import numpy/scipy ({exc}). "
        "Install them with: python3 -m pip install scipy numpy\n"
    )
    sys.exit(3)

INF = math.inf


def rosen(x):
    n = len(x)
    s = 0.0
    g = [0.0] * n
    for i in range(n - 1):
        a = x[i + 1] - x[i] * x[i]
        b = 1.0 - x[i]
        s = s + 100.0 * a * a + b * b
        g[i] = g[i] - 400.0 * x[i] * a - 2.0 * b
        g[i + 1] = g[i + 1] + 200.0 * a
    return s, g


def wrong_rosen(x):
    """Rosenbrock with the gradient's sign flipped: every line search must fail."""
    s, g = rosen(x)
    return s, [-v for v in g]


def quadc(x):
    """Coupled quadratic, targets partly outside [-1, 1]."""
    n = len(x)
    e = [x[i] - (2.0 * math.sin(1.3 * i) + 0.5) for i in range(n)]
    s = 0.0
    g = [0.0] * n
    for i in range(n):
        c = 1.0 + (i % 5)
        s = s + 0.5 * c * e[i] * e[i]
        g[i] = g[i] + c * e[i]
    for i in range(n - 1):
        s = s + 0.3 * e[i] * e[i + 1]
        g[i] = g[i] + 0.3 * e[i + 1]
        g[i + 1] = g[i + 1] + 0.3 * e[i]
    return s, g


def cosmap(x):
    """f(X) = h(d(X)), d = 1 - 0.6 cos X, h smooth with targets in [0.7, 1.3]."""
    n = len(x)
    d = [1.0 - 0.6 * math.cos(v) for v in x]
    s = 0.0
    gd = [0.0] * n
    for i in range(n):
        t = 0.7 + 0.6 * (i / (n - 1))
        e = d[i] - t
        s = s + e * e + 0.05 * (e * e) * (e * e)
        gd[i] = gd[i] + 2.0 * e + 0.2 * (e * e) * e
    for i in range(n - 1):
        e = d[i + 1] - d[i]
        s = s + 0.3 * e * e
        gd[i + 1] = gd[i + 1] + 0.6 * e
        gd[i] = gd[i] - 0.6 * e
    g = [gd[i] * 0.6 * math.sin(x[i]) for i in range(n)]
    return s, g


def nan_far(x):
    """A quadratic that is NaN (value and gradient) outside the square |x_i| <= 2."""
    n = len(x)
    for v in x:
        if abs(v) > 2.0:
            return math.nan, [math.nan] * n
    s = 0.0
    g = [0.0] * n
    for i in range(n):
        e = x[i] - 1.5
        s = s + 10.0 * e * e
        g[i] = 20.0 * e
    return s, g


ROSEN5_X0 = [-1.2, 1.0, -0.5, 0.8, 1.3]
ROSEN10_X0 = [-1.2, 1.0, -0.5, 0.8, 1.3, -0.7, 0.2, 0.9, 1.1, -0.3]
HALF_PI = math.pi / 2.0

# name, function, x0, bounds, options
CASES = [
    ("rosen2", rosen, [-1.2, 1.0], [(-5.0, 5.0)] * 2, {}),
    ("rosen5", rosen, ROSEN5_X0, [(-5.0, 5.0)] * 5, {}),
    ("rosen10", rosen, ROSEN10_X0, [(-5.0, 5.0)] * 10, {}),
    ("rosen2_active", rosen, [-1.2, 1.0], [(-2.0, 0.5), (-2.0, 2.0)], {}),
    ("rosen5_active", rosen, ROSEN5_X0, [(-2.0, 0.8)] * 5, {}),
    ("rosen10_active", rosen, ROSEN10_X0, [(-2.0, 0.7), (0.2, 2.0)] * 5, {}),
    ("rosen5_unbounded", rosen, ROSEN5_X0, [(-INF, INF)] * 5, {}),
    (
        "rosen5_half_bounded",
        rosen,
        ROSEN5_X0,
        [(-INF, 0.9), (0.3, INF), (-INF, INF), (-1.0, INF), (-INF, 0.95)],
        {},
    ),
    ("quadc8", quadc, [0.0] * 8, [(-1.0, 1.0)] * 8, {}),
    ("quadc64", quadc, [0.0] * 64, [(-1.0, 1.0)] * 64, {}),
    ("quadc64_maxcor3", quadc, [0.0] * 64, [(-1.0, 1.0)] * 64, {"maxcor": 3}),
    ("quadc64_unbounded", quadc, [0.0] * 64, [(-INF, INF)] * 64, {}),
    ("cosmap8", cosmap, [HALF_PI] * 8, [(0.0, math.pi)] * 8, {}),
    ("cosmap8_tight", cosmap, [HALF_PI] * 8, [(1.2, 2.0)] * 8, {}),
    ("cosmap16_maxcor5", cosmap, [0.3] * 16, [(0.0, math.pi)] * 16, {"maxcor": 5}),
    ("rosen10_maxiter", rosen, ROSEN10_X0, [(-5.0, 5.0)] * 10, {"maxiter": 5}),
    ("rosen10_maxfun", rosen, ROSEN10_X0, [(-5.0, 5.0)] * 10, {"maxfun": 10}),
    (
        "quadc8_x0_at_bound",
        quadc,
        [1.0, -1.0, 1.0, 0.0, -1.0, 1.0, 0.5, -1.0],
        [(-1.0, 1.0)] * 8,
        {},
    ),
    (
        "rosen5_x0_outside",
        rosen,
        [-3.0, 4.0, 0.1, -2.5, 9.0],
        [(-2.0, 2.0), (-1.0, 1.5), (0.5, 2.0), (-2.0, 2.0), (-2.0, 2.0)],
        {},
    ),
    (
        "quadc8_fixed",
        quadc,
        [0.0] * 8,
        [(-1.0, 1.0), (-1.0, 1.0), (0.25, 0.25)] + [(-1.0, 1.0)] * 5,
        {},
    ),
    ("rosen10_tight", rosen, ROSEN10_X0, [(-5.0, 5.0)] * 10, {"ftol": 0.0, "gtol": 0.0}),
    ("rosen10_maxls2", rosen, ROSEN10_X0, [(-5.0, 5.0)] * 10, {"maxls": 2}),
    ("wrong_gradient", wrong_rosen, [-1.2, 1.0], [(-5.0, 5.0)] * 2, {}),
    ("nan_far", nan_far, [-1.0, 0.0, 0.5], [(-10.0, 10.0)] * 3, {}),
    ("nan_at_x0", nan_far, [0.5, 2.5, -1.0], [(-10.0, 10.0)] * 3, {}),
    ("converged_at_x0", quadc, [1.0, 0.5], [(1.0, 2.0), (0.0, 0.5)], {}),
]


def bits(v):
    return struct.unpack("<Q", struct.pack("<d", float(v)))[0]


def run_case(fun, x0, bounds, opts):
    """One run, with the points the objective is evaluated at.

    The value and the gradient are handed to minimize as two callables (`fun`, `jac`)
    computed by the same function; ScalarFunction calls each once per evaluation, so the
    trace recorded in `value` has one entry per counted evaluation. (With `jac=True`,
    SciPy's MemoizeJac would call the function a second time for the gradient whenever x
    contains NaN, NaN != NaN defeating its cache; the optimisation itself is the same.)
    """
    trace = []

    def value(x):
        xs = [float(v) for v in x]
        trace.append([bits(v) for v in xs])
        return fun(xs)[0]

    def grad(x):
        return np.array(fun([float(v) for v in x])[1], dtype=float)

    r = minimize(
        value,
        np.array(x0, dtype=float),
        jac=grad,
        method="L-BFGS-B",
        bounds=bounds,
        options=dict(opts),
    )
    return r, trace


def main():
    out = []
    for name, fun, x0, bounds, opts in CASES:
        r, trace = run_case(fun, x0, bounds, opts)
        out.append(
            {
                "name": name,
                "x_bits": [bits(v) for v in r.x],
                "fun_bits": bits(r.fun),
                "jac_bits": [bits(v) for v in r.jac],
                "nfev": int(r.nfev),
                "njev": int(r.njev),
                "nit": int(r.nit),
                "status": int(r.status),
                "message": str(r.message),
                "trace": trace,
            }
        )
    json.dump(
        {
            "scipy": scipy.__version__,
            "numpy": np.__version__,
            "cases": out,
        },
        sys.stdout,
    )
    sys.stdout.write("\n")


if __name__ == "__main__":
    main()
