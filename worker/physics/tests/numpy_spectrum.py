#!/usr/bin/env python3
"""Independent reference for physics::spectrum (SPEC.md sections 5-6), with numpy.fft.fft2.

Usage: numpy_spectrum.py INPUT.json  -> prints the result JSON on stdout.

INPUT: {"cases": [{"name": str,
                   "column": {"n": N, "buffer": Nb, "crystal": Nc, "detector": Nd},
                   "recording": {"layers", "samples", "dt_s", "w_ref", "w_travel",
                                 "pulse_period", "velocity": [row-major [layer][sample]]},
                   "bands": [{"omega": [a, b], "mu_over_pi": [a, b]}, ...]}]}
OUTPUT: {"cases": [{"name": str,
                    "windows": {"detector" | "full": {"layers": [first, last],
                                                      "samples": [first, last]}},
                    "L": {window: {taper: {direction: [L per band]}}}}]}

Written from SPEC's formulas, literally and on purpose not like the Rust code: the window is
found by comparing every sample time t_l = l dt_s with its bounds, the axes are masks over
all indices, the periodic Hann comes from numpy.hanning.

Exit status 3 when numpy is missing (the Rust test turns it into a clear failure).
"""
import json
import math
import sys

try:
    import numpy as np
except ImportError:
    print("numpy is not installed for this python3: run `pip install numpy` "
          "(CI installs it)", file=sys.stderr)
    sys.exit(3)


def select(case, window):
    """SPEC 5, Window. Returns (v block, layer indices, sample indices)."""
    rec, col = case["recording"], case["column"]
    layers, samples = rec["layers"], rec["samples"]
    v = np.asarray(rec["velocity"], dtype=np.float64).reshape(layers, samples)
    if window == "full":
        return v, np.arange(layers), np.arange(samples)
    n, nb, nc = col["n"], col["buffer"], col["crystal"]
    k0 = 2 * (1 + nb + nc)
    k1 = 2 * n - 3
    ks = np.arange(k0, k1 + 1)
    dt = rec["dt_s"]
    w_travel = rec["w_travel"]
    t = np.arange(samples) * dt
    tol = 1e-9 * dt
    t_first = (k0 - 1) / w_travel
    t_last = (k1 - 1) / w_travel + rec["pulse_period"]
    ls = np.nonzero((t >= t_first - tol) & (t <= t_last + tol))[0]
    return v[np.ix_(ks, ls)], ks, ls


def hann(n):
    """Periodic Hann 0.5 - 0.5 cos(2 pi j / n), j < n; [1] for n = 1."""
    if n == 1:
        return np.ones(1)
    return np.hanning(n + 1)[:-1]


def quadrants(block, taper):
    """SPEC 5: S on the grid, forward / backward / both (rows p, columns q)."""
    n_z, n_t = block.shape
    if taper == "hann":
        block = block * np.outer(hann(n_z), hann(n_t))
    s = np.abs(np.fft.fft2(block)) ** 2
    p = np.array([i for i in range(n_z) if i <= n_z / 2])
    q = np.array([i for i in range(n_t) if i < n_t / 2])
    forward = s[np.ix_(p, (n_t - q) % n_t)]
    backward = s[np.ix_(p, q)]
    both = forward + backward
    both[:, q == 0] = forward[:, q == 0]
    mu_over_pi = 2.0 * p / n_z
    omega = 8.0 * q / n_t
    return {"forward": forward, "backward": backward, "both": both}, mu_over_pi, omega


def band_energy(grid, mu_over_pi, omega, band, n_z, n_t):
    """SPEC 6: L = sum over cells inside the band of S dOmega dmu."""
    (o_lo, o_hi), (m_lo, m_hi) = band["omega"], band["mu_over_pi"]
    rows = (mu_over_pi >= m_lo - 1e-9) & (mu_over_pi < m_hi - 1e-9)
    cols = (omega >= o_lo - 1e-9) & (omega < o_hi - 1e-9)
    d_mu = 2.0 * math.pi / n_z
    d_omega = 8.0 / n_t
    return float(grid[np.ix_(rows, cols)].sum()) * d_omega * d_mu


def main():
    with open(sys.argv[1], encoding="utf-8") as f:
        data = json.load(f)
    out = []
    for case in data["cases"]:
        windows, energies = {}, {}
        for window in ("detector", "full"):
            block, ks, ls = select(case, window)
            windows[window] = {"layers": [int(ks[0]), int(ks[-1])],
                               "samples": [int(ls[0]), int(ls[-1])]}
            n_z, n_t = block.shape
            energies[window] = {}
            for taper in ("none", "hann"):
                grids, mu_over_pi, omega = quadrants(block, taper)
                energies[window][taper] = {
                    direction: [band_energy(grid, mu_over_pi, omega, b, n_z, n_t)
                                for b in case["bands"]]
                    for direction, grid in grids.items()
                }
        out.append({"name": case["name"], "windows": windows, "L": energies})
    json.dump({"cases": out}, sys.stdout)


if __name__ == "__main__":
    main()
