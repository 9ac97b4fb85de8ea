"""numpy views of what the services answer, so a researcher gets arrays, not JSON lists: a job's best spectrum, a worker's
own evaluation (with and without the gradient), and the five stripes' energies on every
evaluation row, against the real release binaries."""

from __future__ import annotations

import math

import numpy as np
import pytest

import pco
from conftest import BAND, Service, bin_dir, tiny_experiment

# The tiny column: 2 x 2 x 8 cells, a two-layer crystal.
DENSITIES = [1.6, 0.4]


def test_spectrum_is_numpy_arrays_of_the_grid_shape(client, done_job):
    s = client.spectrum(done_job)
    assert isinstance(s, pco.Spectrum)
    mu, omega, energy = s  # unpacks as the three arrays
    assert all(isinstance(a, np.ndarray) and a.dtype == np.float64 for a in s)
    assert mu.ndim == 1 and omega.ndim == 1 and mu.size > 1 and omega.size > 1
    assert energy.shape == (mu.size, omega.size)
    # SPEC section 5: mu / pi = 2 p / n_z from 0, Omega = 8 q / n_t from 0, below Nyquist.
    assert mu[0] == 0.0 and omega[0] == 0.0
    assert np.all(np.diff(mu) > 0) and np.all(np.diff(omega) > 0)
    assert mu[-1] <= 1.0 and omega[-1] < 4.0
    assert np.all(np.isfinite(energy)) and np.all(energy >= 0) and energy.max() > 0
    # The same numbers as the route's JSON, row-major: energy[p, q] = energy[p * Q + q].
    raw = client._json("GET", client._path(done_job, "/spectrum"))
    assert energy.ravel().tolist() == raw["energy"]
    assert mu.tolist() == raw["mu"] and omega.tolist() == raw["omega"]


def test_spectrum_of_an_unknown_job_is_not_found(client):
    with pytest.raises(pco.NotFound):
        client.spectrum("no-such-job")


def test_evaluation_rows_carry_the_five_stripes_as_the_csv_does(client, done_job):
    rows = client.evaluations(done_job)
    assert pco.STRIPE_COLUMNS == ("L_Gamma_1", "L_Gamma_2", "L_Gamma_3", "L_Gamma_4",
                                  "L_Gamma_5")
    for r in rows:
        assert all(isinstance(r[c], float) and math.isfinite(r[c]) and r[c] >= 0
                   for c in pco.STRIPE_COLUMNS), r
        # The job's band is Gamma_2: its energy is the row's band_energy, to the bit.
        assert r["L_Gamma_2"] == r["band_energy"]
    # The best row's stripes are GET /best's.
    best = client.best(done_job)
    best_row = next(r for r in rows if r["densities"] == best["densities"])
    assert [best_row[c] for c in pco.STRIPE_COLUMNS] == best["stripes"]
    # The CSV's columns (pandas), to the bit.
    frame = client.evaluations_frame(done_job)
    for c in pco.STRIPE_COLUMNS:
        assert frame[c].tolist() == [r[c] for r in rows]
    # `after` keeps them; stripes=False leaves the JSON rows as they are.
    later = client.evaluations(done_job, after=2)
    assert [r["seq"] for r in later] == [r["seq"] for r in rows[3:]]
    assert [r["L_Gamma_4"] for r in later] == [r["L_Gamma_4"] for r in rows[3:]]
    plain = client.evaluations(done_job, stripes=False)
    assert not any(c in plain[0] for c in pco.STRIPE_COLUMNS)
    assert plain == [{k: v for k, v in r.items() if k not in pco.STRIPE_COLUMNS} for r in rows]


def test_evaluate_on_a_worker_returns_numpy_arrays(stack):
    a = pco.evaluate(stack.worker.url, DENSITIES, experiment=tiny_experiment())
    # Default bands: SPEC's five stripes, in order.
    assert isinstance(a["band_energy"], np.ndarray) and a["band_energy"].shape == (5,)
    assert np.all(np.isfinite(a["band_energy"])) and np.all(a["band_energy"] >= 0)
    assert "band_gradient" not in a and a["spectrum"] is None
    assert a["densities"].tolist() == DENSITIES
    assert a["steps"] > 0 and a["w_ref"] > 0 and a["fingerprint"]
    # One band, the spectrum asked for.
    b = pco.evaluate(stack.worker.url, DENSITIES, experiment=tiny_experiment(),
                     bands=[BAND], spectrum=True)
    assert b["band_energy"].shape == (1,)
    assert b["band_energy"][0] == a["band_energy"][1]  # BAND is Gamma_2
    s = b["spectrum"]
    assert isinstance(s, pco.Spectrum) and s.energy.shape == (s.mu.size, s.omega.size)


def test_evaluate_with_the_gradient(stack):
    plain = pco.evaluate(stack.worker.url, DENSITIES, experiment=tiny_experiment())
    g = pco.evaluate(stack.worker.url, DENSITIES, experiment=tiny_experiment(), gradient=True)
    grad = g["band_gradient"]
    assert isinstance(grad, np.ndarray) and grad.shape == (5, len(DENSITIES))
    assert np.all(np.isfinite(grad))
    assert isinstance(g["smooth"], bool)
    # API.md: every other field is the same bits as without the gradient.
    assert g["band_energy"].tolist() == plain["band_energy"].tolist()
    # The adjoint agrees with a central difference of the band energy (Gamma_2, layer 1).
    # Densities inside the range on both sides.
    d, h = [1.3, 0.7], 1e-4
    at = pco.evaluate(stack.worker.url, d, experiment=tiny_experiment(), bands=[BAND],
                      gradient=True)
    lo = pco.evaluate(stack.worker.url, [d[0] - h, d[1]], experiment=tiny_experiment(),
                      bands=[BAND])["band_energy"][0]
    hi = pco.evaluate(stack.worker.url, [d[0] + h, d[1]], experiment=tiny_experiment(),
                      bands=[BAND])["band_energy"][0]
    assert at["band_gradient"].shape == (1, 2)
    scale = float(np.abs(at["band_gradient"]).max())
    assert (hi - lo) / (2 * h) == pytest.approx(at["band_gradient"][0, 0], rel=1e-3,
                                                abs=1e-4 * scale)


def test_evaluate_refusals_carry_the_workers_message(stack):
    with pytest.raises(pco.BadRequest) as e:
        pco.evaluate(stack.worker.url, [1.0], experiment=tiny_experiment())
    assert e.value.code and "densit" in e.value.message
    with pytest.raises(ValueError):
        pco.evaluate("127.0.0.1:1", DENSITIES)


def test_evaluate_sends_the_worker_token(tmp_path):
    token = "pco-worker-test-token-71c2"
    w = Service([str(bin_dir() / "worker"), "serve", "--listen", "127.0.0.1:0", "--slots", "1",
                 "--threads-per-slot", "1", "--shutdown-timeout-s", "2"],
                tmp_path / "worker.log", {"PCO_WORKER_TOKEN": token})
    try:
        with pytest.raises(pco.Unauthorized):
            pco.evaluate(w.url, DENSITIES, experiment=tiny_experiment())
        with pytest.raises(pco.Unauthorized):
            pco.evaluate(w.url, DENSITIES, experiment=tiny_experiment(), token="wrong")
        a = pco.evaluate(w.url, DENSITIES, experiment=tiny_experiment(), token=token)
        assert a["band_energy"].shape == (5,)
    finally:
        w.stop()
