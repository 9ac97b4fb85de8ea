"""Fixtures: the real `worker` and `coordinator` release binaries as child processes.

The binaries are looked up in `target/release/` of the repository root, or in
`$PCO_BIN_DIR`; they are not built here (`cargo build --release -p coordinator -p worker`).
Each service is started on `127.0.0.1:0` and its port read from the `listening on
http://ADDR` line it prints on stdout once bound (as the Rust e2e harness,
`tests/src/lib.rs`, does). Two pairs run for the session: an open one, and one whose
coordinator has `PCO_TOKEN` set, for the access tests. Their logs go to files in the
session's temporary folder and are printed when a service fails to start.
"""

from __future__ import annotations

import os
import queue
import subprocess
import threading
import time
from pathlib import Path
from typing import Dict, List, Optional

import pytest

import pco

ROOT = Path(__file__).resolve().parents[3]
TOKEN = "pco-client-test-token-3b9f"


def bin_dir() -> Path:
    d = Path(os.environ["PCO_BIN_DIR"]) if os.environ.get("PCO_BIN_DIR") else ROOT / "target" / "release"
    missing = [b for b in ("coordinator", "worker") if not (d / b).is_file()]
    if missing:
        pytest.exit(
            f"pco client tests: no {' and no '.join(missing)} binary in {d}; build them with "
            "`cargo build --release -p coordinator -p worker` at the repository root, or set "
            "PCO_BIN_DIR to the folder that holds them",
            returncode=2,
        )
    return d


class Service:
    """A child process serving HTTP, killed by :meth:`stop`."""

    def __init__(self, args: List[str], log: Path, env: Optional[Dict[str, str]] = None):
        self.args = args
        self.log_path = log
        full_env = {k: v for k, v in os.environ.items()
                    if k not in ("PCO_TOKEN", "PCO_WORKER_TOKEN", "PCO_REGISTER_TOKEN")}
        full_env.setdefault("RUST_LOG", "warn")
        full_env.update(env or {})
        self._log = log.open("wb")
        self.proc = subprocess.Popen(args, stdout=subprocess.PIPE, stderr=self._log,
                                     stdin=subprocess.DEVNULL, env=full_env)
        found: "queue.Queue[Optional[str]]" = queue.Queue()
        threading.Thread(target=self._drain, args=(found,), daemon=True).start()
        try:
            url = found.get(timeout=60)
        except queue.Empty:
            url = None
        if url is None:
            self.stop()
            raise RuntimeError(f"{' '.join(args)} printed no `listening on` line "
                               f"(exit {self.proc.poll()}); its log:\n{self.log()}")
        self.url = url

    def _drain(self, found: "queue.Queue[Optional[str]]") -> None:
        assert self.proc.stdout is not None
        told = False
        for raw in self.proc.stdout:
            line = raw.decode("utf-8", "replace").strip()
            if not told and line.startswith("listening on "):
                found.put(line[len("listening on "):])
                told = True
        if not told:
            found.put(None)

    def log(self) -> str:
        try:
            return self.log_path.read_text("utf-8", "replace")[-4000:]
        except OSError:
            return ""

    def stop(self) -> None:
        if self.proc.poll() is None:
            self.proc.kill()
        self.proc.wait(timeout=30)
        self._log.close()


class Stack:
    """One worker (`--slots 1`) and a coordinator that uses it."""

    def __init__(self, tmp: Path, token: Optional[str] = None):
        d = bin_dir()
        tmp.mkdir(parents=True, exist_ok=True)
        self.worker = Service(
            [str(d / "worker"), "serve", "--listen", "127.0.0.1:0", "--slots", "1",
             "--threads-per-slot", "1", "--shutdown-timeout-s", "2"],
            tmp / "worker.log")
        env = {"PCO_TOKEN": token} if token else {}
        try:
            self.coordinator = Service(
                [str(d / "coordinator"), "serve", "--listen", "127.0.0.1:0",
                 "--db", str(tmp / "db"), "--worker", self.worker.url,
                 "--health-interval", "0.2"],
                tmp / "coordinator.log", env)
        except Exception:
            self.worker.stop()
            raise
        self.url = self.coordinator.url
        self.token = token

    def client(self, **kwargs) -> pco.Client:
        kwargs.setdefault("token", self.token)
        return pco.Client(self.url, **kwargs)

    def stop(self) -> None:
        self.coordinator.stop()
        self.worker.stop()


@pytest.fixture(scope="session")
def stack(tmp_path_factory):
    s = Stack(tmp_path_factory.mktemp("open"))
    yield s
    s.stop()


@pytest.fixture(scope="session")
def secured(tmp_path_factory):
    s = Stack(tmp_path_factory.mktemp("secured"), token=TOKEN)
    yield s
    s.stop()


@pytest.fixture()
def client(stack) -> pco.Client:
    c = stack.client()
    yield c
    c.close()


# -- tiny jobs: a few milliseconds of physics per evaluation ----------------------------

_counter = iter(range(1, 1_000_000))


def unique(prefix: str) -> str:
    return f"{prefix}-{os.getpid()}-{next(_counter)}-{time.monotonic_ns() % 10**6}"


def tiny_experiment(**extra) -> dict:
    """The Rust e2e harness's tiny column (2 x 2 x 8, a two-layer crystal)."""
    e = {"column": {"k": 2, "n": 8, "buffer": 1, "crystal": 2, "detector": 3}}
    e.update(extra)
    return e


def slow_experiment(**extra) -> dict:
    """A column about 0.1 s per evaluation (the full lateral cell), to be caught running."""
    e = {"column": {"k": 2, "n": 20, "buffer": 1, "crystal": 2, "detector": 15},
         "lateral": "full"}
    e.update(extra)
    return e


BAND = {"omega": [0.0, 2.0], "mu_over_pi": [0.2, 0.4]}


def tiny_job(name: str, maxfev: int = 12, experiment: Optional[dict] = None) -> dict:
    return {"name": name, "experiment": experiment or tiny_experiment(), "band": BAND,
            "optimizer": {"maxfev": maxfev, "xtol": 1e-3, "ftol": 1e-3}}


@pytest.fixture(scope="session")
def done_job(stack):
    """One tiny job run to the end, shared by the read-only tests."""
    c = stack.client()
    job = c.submit(tiny_job(unique("done"), maxfev=15))
    final = c.wait(job, progress=False, timeout=180)
    assert final["status"] == "succeeded", final
    return final
