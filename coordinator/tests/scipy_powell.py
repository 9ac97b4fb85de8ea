#!/usr/bin/env python3
"""Reference runs of scipy.optimize.minimize(method="Powell") for tests/powell_scipy.rs.

Prints one JSON object on stdout: {"scipy": version, "numpy": version, "cases": [...]},
each case with x, fun, nfev, nit, status, message and direc. Floats are given both as
text (repr) and as IEEE-754 bit patterns (unsigned 64-bit integers) so that the Rust side
can compare bit for bit and NaN/inf survive JSON.

The objectives are written with explicit scalar loops (no NumPy reductions) and math.cos,
so that the Rust test evaluates exactly the same floating-point expressions in the same
order. Keep the two files in sync: the case names are the contract.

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
        f"scipy_powell.py: cannot import numpy/scipy ({exc}). "
        "Install them with: python3 -m pip install scipy numpy\n"
    )
    sys.exit(3)


def rosen(x):
    s = 0.0
    for i in range(len(x) - 1):
        a = float(x[i + 1]) - float(x[i]) * float(x[i])
        b = 1.0 - float(x[i])
        s = s + 100.0 * a * a + b * b
    return s


def quad(x):
    n = len(x)
    e = [float(x[i]) - (0.3 * i - 0.5) for i in range(n)]
    s = 0.0
    for i in range(n):
        s = s + (i + 1.0) * e[i] * e[i]
    for i in range(n - 1):
        s = s + 0.4 * e[i] * e[i + 1]
    return s


def cosmap(x):
    """f(X) = g(d(X)), d = 1 - 0.6 cos X in [0.4, 1.6], g smooth, interior minimum."""
    n = len(x)
    d = [1.0 - 0.6 * math.cos(float(v)) for v in x]
    s = 0.0
    for i in range(n):
        t = 0.7 + 0.6 * (i / (n - 1))
        e = d[i] - t
        s = s + e * e + 0.05 * (e * e) * (e * e)
    for i in range(n - 1):
        e = d[i + 1] - d[i]
        s = s + 0.3 * e * e
    return s


def nan_region(x):
    if abs(float(x[0])) > 3.0 or abs(float(x[1])) > 3.0:
        return math.nan
    a = float(x[0]) - 1.0
    b = float(x[1]) - 0.5
    return a * a + b * b


def nan_everywhere(x):
    return math.nan


def inf_everywhere(x):
    return math.inf


ROSEN8_X0 = [-1.2, 1.0, -0.5, 0.8, 1.3, -0.7, 0.2, 0.9]
QUAD_DIREC = [
    [0.0, 0.0, 2.0, 0.0, 0.0],
    [1.0, 1.0, 0.0, 0.0, 0.0],
    [0.0, 1.0, 0.0, 0.0, 0.0],
    [0.0, 0.0, 0.0, 1.0, -1.0],
    [0.0, 0.0, 0.0, 0.5, 0.5],
]

# name, function, x0, options
CASES = [
    ("rosen2", rosen, [-1.2, 1.0], {}),
    ("rosen8", rosen, ROSEN8_X0, {}),
    ("quad5", quad, [0.0] * 5, {}),
    ("cosmap4", cosmap, [math.pi / 2.0] * 4, {}),
    ("cosmap6", cosmap, [math.pi / 2.0] * 6, {}),
    ("cosmap8", cosmap, [math.pi / 2.0] * 8, {}),
    ("rosen2_tight", rosen, [-1.2, 1.0], {"xtol": 1e-8, "ftol": 1e-12}),
    ("cosmap8_loose", cosmap, [math.pi / 2.0] * 8, {"xtol": 1e-2, "ftol": 1e-3}),
    ("quad5_direc", quad, [0.0] * 5, {"direc": QUAD_DIREC}),
    ("quad5_maxfev", quad, [0.0] * 5, {"maxfev": 37}),
    ("rosen2_maxiter", rosen, [-1.2, 1.0], {"maxiter": 3}),
    ("rosen8_maxfev_maxiter", rosen, ROSEN8_X0, {"maxfev": 5000, "maxiter": 10}),
    ("nan_region", nan_region, [0.0, 0.0], {}),
    ("nan_everywhere", nan_everywhere, [1.0, 2.0], {}),
    ("inf_everywhere", inf_everywhere, [1.0, 2.0], {}),
]


def bits(v):
    return struct.unpack("<Q", struct.pack("<d", float(v)))[0]


def main():
    out = []
    for name, fun, x0, opts in CASES:
        r = minimize(fun, np.array(x0, dtype=float), method="Powell", options=dict(opts))
        direc = np.asarray(r.direc, dtype=float)
        out.append(
            {
                "name": name,
                "x": [repr(float(v)) for v in r.x],
                "x_bits": [bits(v) for v in r.x],
                "fun": repr(float(r.fun)),
                "fun_bits": bits(r.fun),
                "nfev": int(r.nfev),
                "nit": int(r.nit),
                "status": int(r.status),
                "message": str(r.message),
                "direc_bits": [[bits(v) for v in row] for row in direc],
            }
        )
    json.dump(
        {"scipy": scipy.__version__, "numpy": np.__version__, "cases": out},
        sys.stdout,
    )
    sys.stdout.write("\n")


if __name__ == "__main__":
    main()
