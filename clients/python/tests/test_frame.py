"""`evaluations_frame` (from `GET /v1/jobs/{id}/evaluations.csv`) and the README's
notebook example."""

from __future__ import annotations

import math
import re

import pytest

from conftest import ROOT, TOKEN, tiny_job, unique

pd = pytest.importorskip("pandas")


def test_the_frame_has_one_row_per_evaluation_with_the_jsons_values(client, done_job):
    rows = client.evaluations(done_job)
    df = client.evaluations_frame(done_job)
    assert len(df) == len(rows) == done_job["nfev"]
    assert list(df["seq"]) == list(range(done_job["nfev"]))
    for r, value, be in zip(rows, df["value"], df["band_energy"]):
        if r["value"] is None:
            assert not math.isfinite(value)
        else:
            assert value == r["value"]  # the same bits: printed shortest, parsed round trip
        assert be == r["band_energy"]
    assert list(df["x0"]) == [r["x"][0] for r in rows]
    assert list(df["x1"]) == [r["x"][1] for r in rows]
    assert list(df["d1"]) == [r["densities"][1] for r in rows]
    assert list(df["source"]) == [r["source"] for r in rows]
    assert list(df["phase"]) == [r["phase"] for r in rows]
    assert list(df["step"]) == [r["step"] for r in rows]
    assert list(df.columns) == (
        ["seq", "source", "worker", "elapsed_s", "band_energy", "value",
         "x0", "x1", "d0", "d1", "created_at", "phase", "start", "step"]
        + [f"L_Gamma_{i}" for i in range(1, 6)] + ["g0", "g1"])
    # A Powell job computes no gradient: NaN in the frame, null in the JSON.
    assert all(r["gradient"] is None for r in rows)
    assert df["g0"].isna().all() and df["g1"].isna().all()
    assert str(df["created_at"].dtype).startswith("datetime64")
    assert list(df["created_at"]) == list(pd.to_datetime([r["created_at"] for r in rows], utc=True))
    # Gamma_2 is the job's band (conftest.BAND): its stripe column is the band energy.
    assert list(df["L_Gamma_2"]) == list(df["band_energy"])


def test_the_frame_of_an_unknown_job_is_not_found(client):
    import pco
    with pytest.raises(pco.NotFound):
        client.evaluations_frame("no-such-job")


def readme_examples() -> list:
    text = (ROOT / "clients" / "python" / "README.md").read_text()
    blocks = re.findall(r"```python\n(.*?)```", text, re.S)
    assert blocks, "no ```python block in clients/python/README.md"
    return blocks


def readme_example() -> str:
    return readme_examples()[0]


def test_the_readme_example_is_five_lines():
    assert len(readme_example().strip().splitlines()) == 5


def test_the_readme_examples_run_with_the_token(secured, tmp_path, monkeypatch):
    """The README's blocks in order, as a user pastes them, against the coordinator with
    PCO_TOKEN (the example reads it from the environment) on a tiny job: the objective's
    plot, the spectrum's, one evaluation on the worker."""
    pytest.importorskip("matplotlib")
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import numpy as np

    first, spectrum, evaluate = readme_examples()[:3]
    url = re.search(r'pco\.Client\("([^"]+)", token=os\.environ\.get\("PCO_TOKEN"\)\)', first).group(1)
    job_file = re.search(r'submit\("([^"]+)"\)', first).group(1)
    assert job_file == "examples/quick.toml" and (ROOT / job_file).is_file()
    # The same lines against the test coordinator, on a tiny job instead of quick.toml
    # (a minute of simulation).
    (tmp_path / "examples").mkdir()
    import json
    (tmp_path / "examples" / "quick.json").write_text(json.dumps(tiny_job(unique("readme"))))
    code = first.replace(url, secured.url).replace(job_file, "examples/quick.json")
    monkeypatch.chdir(tmp_path)
    monkeypatch.setenv("PCO_TOKEN", TOKEN)
    monkeypatch.delenv("PCO_WORKER_TOKEN", raising=False)
    scope: dict = {}
    exec(compile(code, "README.md", "exec"), scope)
    ax = plt.gca()
    line = ax.get_lines()[0]
    assert len(line.get_ydata()) == scope["df"].shape[0] > 0
    assert ax.get_yscale() == "log"
    exec(compile(spectrum, "README.md", "exec"), scope)
    assert scope["energy"].shape == (scope["mu"].size, scope["omega"].size)
    assert plt.gca().collections, "no pcolormesh drawn"
    worker = re.search(r'pco\.evaluate\("([^"]+)"', evaluate).group(1)
    exec(compile(evaluate.replace(worker, secured.worker.url), "README.md", "exec"), scope)
    assert isinstance(scope["a"]["band_energy"], np.ndarray) and scope["a"]["band_energy"].shape == (5,)
    assert scope["a"]["band_gradient"].shape == (5, 8)
    plt.close("all")
