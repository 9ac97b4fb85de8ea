"""A coordinator with `PCO_TOKEN`: the token on every call, 401 without it."""

from __future__ import annotations

import pytest

import pco
from conftest import TOKEN, tiny_job, unique


@pytest.mark.parametrize("token", [None, "wrong-token"])
def test_a_missing_or_wrong_token_is_unauthorized(secured, token):
    c = pco.Client(secured.url, token=token)
    for call in (c.jobs, lambda: c.job("x"), lambda: c.submit(tiny_job("x"))):
        with pytest.raises(pco.Unauthorized) as e:
            call()
        assert e.value.status == 401 and e.value.code == "unauthorized"
        assert isinstance(e.value, pco.ApiError)


def test_the_token_goes_with_every_call(secured, tmp_path):
    c = pco.Client(secured.url, token=TOKEN)
    assert "token=..." in repr(c) and TOKEN not in repr(c)
    job = c.submit(tiny_job(unique("auth"), maxfev=6))
    final = c.wait(job, progress=False, timeout=180)
    assert final["status"] == "succeeded"
    assert job["id"] in [j["id"] for j in c.jobs()]
    assert len(c.evaluations(job)) == final["nfev"]
    with pytest.raises(pco.Conflict):
        c.cancel(job)
    with pytest.raises(pco.Conflict):
        c.resume(job)
    assert (c.report(job, tmp_path / "r") / "result.json").is_file()
    campaign = tmp_path / "c.toml"
    campaign.write_text(f"""
name = "{unique('auth-campaign')}"
[[fixed]]
id = "h"
experiment = {{ column = {{ k = 2, n = 8, buffer = 1, crystal = 2, detector = 3 }} }}
""")
    assert c.submit_campaign(campaign)["fixed"][0]["entry"] == "h"
    assert c.workers()
