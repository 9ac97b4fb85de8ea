"""What needs no server: safe report extraction, the error classes, job files."""

from __future__ import annotations

import io
import sys
import tarfile

import pytest

import pco
from pco._errors import from_response


def tar_of(*members) -> bytes:
    buf = io.BytesIO()
    with tarfile.open(fileobj=buf, mode="w") as tar:
        for name, kind in members:
            info = tarfile.TarInfo(name)
            if kind == "file":
                data = b"hello"
                info.size = len(data)
                tar.addfile(info, io.BytesIO(data))
            elif kind == "dir":
                info.type = tarfile.DIRTYPE
                tar.addfile(info)
            elif kind == "symlink":
                info.type = tarfile.SYMTYPE
                info.linkname = "/etc/passwd"
                tar.addfile(info)
            elif kind == "hardlink":
                info.type = tarfile.LNKTYPE
                info.linkname = "a.txt"
                tar.addfile(info)
    return buf.getvalue()


def test_a_plain_archive_is_extracted(tmp_path):
    out = pco.extract_tar(tar_of(("a.txt", "file"), ("sub", "dir"), ("sub/b.txt", "file")),
                          tmp_path / "new" / "folder")
    assert out == tmp_path / "new" / "folder"
    assert (out / "a.txt").read_bytes() == b"hello"
    assert (out / "sub" / "b.txt").read_bytes() == b"hello"


@pytest.mark.parametrize("bad", [
    ("/tmp/evil.txt", "file"),
    ("../evil.txt", "file"),
    ("sub/../../evil.txt", "file"),
    ("sub\\..\\evil.txt", "file"),
    ("link", "symlink"),
    ("hard", "hardlink"),
])
def test_an_unsafe_member_refuses_the_whole_archive(tmp_path, bad):
    dest = tmp_path / "out"
    with pytest.raises(pco.UnsafeArchive):
        pco.extract_tar(tar_of(("a.txt", "file"), bad), dest)
    assert not dest.exists()  # nothing extracted, not even the safe member
    assert not (tmp_path / "evil.txt").exists()


@pytest.mark.parametrize("status,cls", [
    (400, pco.BadRequest), (401, pco.Unauthorized), (404, pco.NotFound),
    (409, pco.Conflict), (413, pco.PayloadTooLarge), (415, pco.UnsupportedMediaType),
    (418, pco.ClientError), (500, pco.ServerError), (503, pco.Unavailable),
])
def test_errors_are_classed_by_status(status, cls):
    e = from_response(status, "", {"error": {"code": "c", "message": "m"}})
    assert type(e) is cls and isinstance(e, pco.ApiError)
    assert (e.status, e.code, e.message) == (status, "c", "m")
    assert isinstance(e, pco.ServerError) == (status >= 500)


def test_a_body_not_in_the_api_shape_keeps_its_text():
    e = from_response(502, "<html>Bad gateway</html>", None)
    assert isinstance(e, pco.ServerError)
    assert e.code == "http_502" and "Bad gateway" in e.message


def test_load_job_reads_toml_and_json(tmp_path):
    (tmp_path / "j.toml").write_text('name = "a"\n[band]\nomega = [0.0, 2.0]\nmu_over_pi = [0.6, 0.8]\n')
    (tmp_path / "j.json").write_text('{"name": "a", "band": {"omega": [0.0, 2.0], "mu_over_pi": [0.6, 0.8]}}')
    assert pco.load_job(tmp_path / "j.toml") == pco.load_job(tmp_path / "j.json")
    with pytest.raises(FileNotFoundError):
        pco.load_job(tmp_path / "missing.toml")


def test_the_readme_quick_example_is_a_job_file():
    from conftest import ROOT
    job = pco.load_job(ROOT / "examples" / "quick.toml")
    assert job["name"] == "quick" and "band" in job


def test_evaluations_frame_without_pandas_says_how_to_get_it(monkeypatch):
    monkeypatch.setitem(sys.modules, "pandas", None)  # import pandas -> ImportError
    c = pco.Client("http://127.0.0.1:9")  # never reached
    with pytest.raises(ImportError, match=r"pco-client\[pandas\]"):
        c.evaluations_frame("any")


def test_a_url_without_scheme_is_refused():
    with pytest.raises(ValueError, match="http"):
        pco.Client("127.0.0.1:7070")


def test_server_sent_events_are_parsed_by_the_whatwg_rules():
    lines = ["event: evaluation", "id: 3", 'data: {"seq": 3}', "",
             ": keep-alive", "",
             "event: status", "data: {\"status\":", "data:  \"running\"}", "",
             "data: plain", "",
             "event: evaluation", "id: 4", "data: {\"seq\": 4"]  # cut off: dropped
    assert list(pco.parse_sse(lines)) == [
        pco.Event("evaluation", "3", {"seq": 3}),
        pco.Event("status", "3", {"status": "running"}),
        pco.Event("message", "3", "plain"),
    ]
