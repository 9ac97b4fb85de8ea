#!/usr/bin/env python3
"""Offline checks of deploy/: what can be known without Docker, a cluster or systemd as PID 1.

- every YAML file parses (duplicate keys are errors, as kubectl's strict decoding has them);
- the Dockerfile has its two stages, the locked build of both binaries, the non-root user,
  the health check, the ports and the /data volume;
- docker-compose.yml: a coordinator whose named volume holds the --db file, a worker service
  that scales (no fixed name, hostname or host port), registers under its own address with
  the coordinator's port, and whose shell command parses; tokens from the env files;
- Kubernetes: kustomization files list existing resources and every base manifest; the
  coordinator StatefulSet of one mounts its claim where --db points; probes hit /healthz on
  the port --listen binds; Services select the pods and reach their ports; workers register
  through the coordinator Service under their pod IP; CPU = slots; tokens from the Secret the
  overlay generates; `kubectl kustomize` / `kustomize build` of the overlay when available;
- systemd units: the settings that matter, then `systemd-analyze verify` (in a scratch root
  with stub binaries, so a missing /usr/local/bin/worker is not an error) and the exposure
  score of `systemd-analyze security --offline`, when systemd-analyze is available;
- tokens, least privilege: every coordinator (compose, k8s, systemd) receives PCO_TOKEN,
  PCO_REGISTER_TOKEN and PCO_WORKER_TOKEN; every worker PCO_REGISTER_TOKEN and
  PCO_WORKER_TOKEN and never PCO_TOKEN (the users' API token);
- every flag the manifests pass exists in `worker serve --help` / `coordinator serve --help`,
  when built binaries are at hand ($PCO_BIN_DIR, else target/release or target/debug);
- static workers: every `--worker URL` the examples name is a URL the worker there accepts
  the derived bearer for (its --advertise-url or a --public-url, normalised as both
  binaries normalise it);
- example token files hold no token;
- smoke (with the binaries): the manifests' command lines on loopback, each worker given the
  tokens its manifest gives it; registration refused with PCO_TOKEN, taken with
  PCO_REGISTER_TOKEN, which opens nothing else (and even then refused for a URL that does
  not answer GET /v1/info, or a link-local one); each worker opens /v1/* for the bearer
  derived for the URL it registered (HMAC-SHA256 of PCO_WORKER_TOKEN and the URL) and
  refuses the one derived for another URL.

Prints one line per check and, last, `N passed, M failed, K skipped`; exits 1 on any failure.
Usage: python3 deploy/check_manifests.py
"""

from __future__ import annotations

import hashlib
import hmac
import json
import os
import queue
import re
import secrets
import shlex
import shutil
import signal
import socket
import subprocess
import sys
import tempfile
import threading
import time
import traceback
import urllib.error
import urllib.parse
import urllib.request
from pathlib import Path, PurePosixPath

try:
    import yaml
except ImportError:  # check.sh installs it; say so plainly when run alone
    print("FAIL  PyYAML is not installed (python3 -m pip install pyyaml)")
    print("0 passed, 1 failed, 0 skipped")
    sys.exit(1)

DEPLOY = Path(__file__).resolve().parent
ROOT = DEPLOY.parent

IMAGE = "pco-optimizer"  # the image name compose builds and the k8s base refers to
UID = 10001
SECRET_KEYS = ("PCO_TOKEN", "PCO_REGISTER_TOKEN", "PCO_WORKER_TOKEN")
# Least privilege: the coordinator holds all three; a worker the registration credential and
# its own bearer token, never the users' API token (it reads and submits jobs).
COORDINATOR_KEYS = SECRET_KEYS
WORKER_KEYS = ("PCO_REGISTER_TOKEN", "PCO_WORKER_TOKEN")
WORKER_FORBIDDEN = ("PCO_TOKEN",)
# File names real tokens live in (git-ignored; only their *.example are committed).
TOKEN_FILES = ("tokens.env", "tokens", "worker-tokens.env", "worker-tokens")
WORKER_SHUTDOWN_S = 60  # worker serve --shutdown-timeout-s default
COORDINATOR_SHUTDOWN_S = 10  # the coordinator's search shutdown wait

# ---------------------------------------------------------------------------------------
# Bookkeeping


class Results:
    def __init__(self) -> None:
        self.passed = 0
        self.failed = 0
        self.skipped = 0

    def ok(self, name: str, cond: bool, detail: str = "") -> bool:
        if cond:
            self.passed += 1
            print(f"ok    {name}")
        else:
            self.failed += 1
            print(f"FAIL  {name}" + (f": {detail}" if detail else ""))
        return cond

    def fail(self, name: str, detail: str) -> None:
        self.ok(name, False, detail)

    def skip(self, name: str, reason: str) -> None:
        self.skipped += 1
        print(f"skip  {name}: {reason}")


R = Results()
# (source, binary, args) of every command line the manifests run, for the flag check.
COMMANDS: list[tuple[str, str, list[str]]] = []
# source (as in COMMANDS) -> the token variables that manifest gives the process; the smoke
# test starts each worker with exactly those.
TOKEN_ENV: dict[str, set[str]] = {}


def section(title: str):
    """Runs a group of checks; an exception inside it is one failure, not a crash."""

    def wrap(fn):
        def run(*a, **k):
            print(f"-- {title}")
            try:
                return fn(*a, **k)
            except Exception as e:  # noqa: BLE001 - a broken manifest must not hide the rest
                R.fail(f"{title}: checks completed", f"{type(e).__name__}: {e}")
                traceback.print_exc(limit=3, file=sys.stdout)
                return None

        return run

    return wrap


def rel(p: Path) -> str:
    try:
        return str(p.relative_to(ROOT))
    except ValueError:
        return str(p)


# ---------------------------------------------------------------------------------------
# YAML with duplicate keys rejected


class StrictLoader(yaml.SafeLoader):
    pass


def _mapping(loader: StrictLoader, node: yaml.MappingNode, deep: bool = False):
    seen = set()
    for key_node, _ in node.value:
        key = loader.construct_object(key_node, deep=deep)
        if key == "<<":
            continue
        if key in seen:
            raise yaml.constructor.ConstructorError(
                None, None, f"duplicate key {key!r}", key_node.start_mark
            )
        seen.add(key)
    return loader.construct_mapping(node, deep=deep)


StrictLoader.add_constructor(yaml.resolver.BaseResolver.DEFAULT_MAPPING_TAG, _mapping)


def load_all(path: Path) -> list:
    with path.open(encoding="utf-8") as f:
        return [d for d in yaml.load_all(f, Loader=StrictLoader) if d is not None]


# ---------------------------------------------------------------------------------------
# Small helpers


def flag(args: list[str], name: str) -> str | None:
    """The value of `--name V` or `--name=V` in an argument list (last one wins)."""
    value = None
    for i, a in enumerate(args):
        if a == name and i + 1 < len(args):
            value = args[i + 1]
        elif a.startswith(name + "="):
            value = a[len(name) + 1 :]
    return value


def port_of(addr: str | None) -> int | None:
    if not addr:
        return None
    m = re.search(r":(\d+)$", addr.rstrip("/"))
    return int(m.group(1)) if m else None


def url_parts(url: str | None) -> tuple[str | None, str | None, int | None]:
    """(scheme, host, port) of http://host:port[/...]."""
    if not url:
        return None, None, None
    m = re.match(r"^(\w+)://(\[[^\]]+\]|[^:/]+)(?::(\d+))?(/.*)?$", url)
    if not m:
        return None, None, None
    return m.group(1), m.group(2), int(m.group(3)) if m.group(3) else None


def seconds(v) -> float | None:
    """Compose/systemd durations: 75, "75s", "1m15s", "2min"."""
    if v is None:
        return None
    if isinstance(v, (int, float)):
        return float(v)
    total, s = 0.0, str(v).strip()
    units = {"h": 3600, "m": 60, "min": 60, "s": 1, "sec": 1, "ms": 0.001, "us": 1e-6}
    parts = re.findall(r"(\d+(?:\.\d+)?)\s*([a-z]*)", s)
    if not parts or "".join(n + u for n, u in parts) != s.replace(" ", ""):
        return None
    for n, u in parts:
        if u not in units and u != "":
            return None
        total += float(n) * units.get(u or "s", 1)
    return total


def normalise_url(url: str) -> str:
    """The worker URL as both binaries normalise it (net::credential::normalise_url):
    scheme and host in lower case, a default port dropped, no trailing slash."""
    u = urllib.parse.urlsplit(url.strip())
    scheme, host = u.scheme.lower(), (u.hostname or "").lower()
    if ":" in host:
        host = f"[{host}]"
    port = u.port
    if port is not None and (scheme, port) not in (("http", 80), ("https", 443)):
        host = f"{host}:{port}"
    return f"{scheme}://{host}{u.path}".rstrip("/")


def derived_bearer(token: str, url: str) -> str:
    """What the coordinator presents to the worker at url: hex(HMAC-SHA256(token, url))."""
    return hmac.new(token.encode(), normalise_url(url).encode(), hashlib.sha256).hexdigest()


def commented_values(path: Path) -> dict[str, list[str]]:
    """`#KEY=value` example lines of an env file (the suggestions it ships commented out)."""
    out: dict[str, list[str]] = {}
    for line in path.read_text(encoding="utf-8").splitlines():
        m = re.fullmatch(r"#\s*([A-Z_][A-Z0-9_]*)=(.*)", line.strip())
        if m:
            out.setdefault(m.group(1), []).append(m.group(2).strip())
    return out


def env_file_values(path: Path) -> dict[str, str]:
    out = {}
    for line in path.read_text(encoding="utf-8").splitlines():
        line = line.strip()
        if not line or line.startswith("#"):
            continue
        k, _, v = line.partition("=")
        out[k.strip()] = v.strip()
    return out


def token_keys_check(where: str, role: str, got: set[str], how: str) -> None:
    """The tokens a workload receives: all three for the coordinator; for a worker the
    registration and worker tokens, and never PCO_TOKEN."""
    want = COORDINATOR_KEYS if role == "coordinator" else WORKER_KEYS
    R.ok(f"{where}: {role} receives {', '.join(want)} ({how})", set(want) <= got, f"receives {sorted(got)}")
    if role == "worker":
        bad = sorted(got & set(WORKER_FORBIDDEN))
        R.ok(f"{where}: worker does not receive {', '.join(WORKER_FORBIDDEN)} (least privilege; {how})", not bad, f"receives {bad}")


def cpu_quantity(v) -> float | None:
    if v is None:
        return None
    s = str(v)
    return float(s[:-1]) / 1000 if s.endswith("m") else float(s)


def worker_drain(args: list[str]) -> float:
    """How long a worker's graceful shutdown may take: --shutdown-timeout-s or its default."""
    v = flag(args, "--shutdown-timeout-s")
    return float(v) if v is not None else WORKER_SHUTDOWN_S


# ---------------------------------------------------------------------------------------
# Checks


@section("YAML parses")
def check_yaml() -> None:
    files = sorted(p for p in DEPLOY.rglob("*") if p.suffix in (".yml", ".yaml"))
    R.ok("YAML files found under deploy/", len(files) >= 6, f"found {len(files)}")
    for p in files:
        try:
            docs = load_all(p)
            R.ok(f"{rel(p)} parses ({len(docs)} document(s))", len(docs) > 0, "empty")
        except yaml.YAMLError as e:
            R.fail(f"{rel(p)} parses", str(e).replace("\n", " "))


def dockerfile_instructions(path: Path) -> list[tuple[str, str]]:
    """(INSTRUCTION, rest) with continuation lines joined and comments dropped."""
    out, buf = [], ""
    for raw in path.read_text(encoding="utf-8").splitlines():
        line = raw.strip()
        if not buf and (not line or line.startswith("#")):
            continue
        if buf and line.startswith("#"):
            continue
        if line.endswith("\\"):
            buf += line[:-1] + " "
            continue
        buf += line
        word, _, rest = buf.strip().partition(" ")
        out.append((word.upper(), rest.strip()))
        buf = ""
    return out


@section("Dockerfile")
def check_dockerfile() -> dict:
    path = DEPLOY / "Dockerfile"
    ins = dockerfile_instructions(path)
    stages: list[list[tuple[str, str]]] = []
    for word, rest in ins:
        if word == "FROM":
            stages.append([])
        if stages:
            stages[-1].append((word, rest))
    R.ok("Dockerfile: two stages", len(stages) == 2, f"{len(stages)} FROM lines")
    if len(stages) < 2:
        return {}
    build, run = stages[0], stages[-1]
    R.ok(
        "Dockerfile: builder stage FROM rust:1-bookworm AS builder",
        re.fullmatch(r"rust:1-bookworm\s+AS\s+builder", build[0][1], re.I) is not None,
        build[0][1],
    )
    build_runs = " ".join(r for w, r in build if w == "RUN")
    R.ok(
        "Dockerfile: cargo build --release --locked -p worker -p coordinator",
        re.search(r"cargo build --release --locked -p worker -p coordinator\b", build_runs)
        is not None,
    )
    R.ok(
        "Dockerfile: RUSTFLAGS build argument, unset when empty (keeps .cargo/config.toml's x86-64-v3)",
        any(w == "ARG" and r.split("=")[0] == "RUSTFLAGS" for w, r in build)
        and "unset RUSTFLAGS" in build_runs,
    )
    config = (ROOT / ".cargo" / "config.toml").read_text(encoding="utf-8")
    R.ok(
        ".cargo/config.toml still builds for x86-64-v3 (the Dockerfile documents it)",
        "x86-64-v3" in config and "x86-64-v3" in path.read_text(encoding="utf-8"),
    )
    R.ok(
        "Dockerfile: runtime stage FROM debian:bookworm-slim",
        run[0][1].split()[0] == "debian:bookworm-slim",
        run[0][1],
    )
    run_runs = " ".join(r for w, r in run if w == "RUN")
    R.ok("Dockerfile: runtime installs ca-certificates", "ca-certificates" in run_runs)
    copies = [r for w, r in run if w == "COPY" and "--from=builder" in r]
    R.ok(
        "Dockerfile: both binaries copied to /usr/local/bin",
        any("worker" in c and "coordinator" in c and "/usr/local/bin" in c for c in copies),
        str(copies),
    )
    users = [r for w, r in run if w == "USER"]
    R.ok(
        f"Dockerfile: runs as uid {UID} (numeric, so runAsNonRoot can check it)",
        bool(users) and users[-1].split(":")[0] == str(UID),
        str(users),
    )
    R.ok(
        f"Dockerfile: user {UID} created and owns /data",
        f"--uid {UID}" in run_runs and f"chown {UID}:{UID} /data" in run_runs,
    )
    hc = [r for w, r in run if w == "HEALTHCHECK"]
    R.ok("Dockerfile: HEALTHCHECK on /healthz", bool(hc) and "/healthz" in hc[-1], str(hc))
    if hc and "curl" in hc[-1]:
        R.ok("Dockerfile: curl installed for the HEALTHCHECK", re.search(r"\bcurl\b", run_runs) is not None)
    exposed = {p.split("/")[0] for w, r in run if w == "EXPOSE" for p in r.split()}
    R.ok("Dockerfile: EXPOSE 8080 (coordinator) and 8081 (worker)", {"8080", "8081"} <= exposed, str(exposed))
    vols = [r for w, r in run if w == "VOLUME"]
    R.ok("Dockerfile: VOLUME /data", any("/data" in v for v in vols), str(vols))
    cmd = [r for w, r in run if w == "CMD"]
    info: dict = {}
    if R.ok("Dockerfile: CMD in exec form", bool(cmd) and cmd[-1].startswith("["), str(cmd)):
        args = yaml.safe_load(cmd[-1])  # a JSON array is YAML
        info["cmd"] = args
        COMMANDS.append(("Dockerfile CMD", args[0], args[1:]))
        db = flag(args, "--db")
        R.ok("Dockerfile: CMD's --db lies in the /data volume", bool(db) and db.startswith("/data/"), str(db))
    # `docker build -f deploy/Dockerfile .` reads deploy/Dockerfile.dockerignore.
    ignore = DEPLOY / "Dockerfile.dockerignore"
    R.ok(
        "Dockerfile.dockerignore keeps target/ and .git out of the context, .cargo in",
        ignore.exists()
        and "**/target" in ignore.read_text(encoding="utf-8")
        and ".git" in ignore.read_text(encoding="utf-8")
        and ".cargo" not in [l.strip() for l in ignore.read_text(encoding="utf-8").splitlines()],
    )
    return info


def compose_shell_words(cmd) -> list[str]:
    if isinstance(cmd, str):
        return shlex.split(cmd)
    return [str(c) for c in cmd]


@section("docker-compose.yml")
def check_compose() -> None:
    path = DEPLOY / "docker-compose.yml"
    doc = load_all(path)[0]
    services = doc.get("services") or {}
    R.ok("compose: services coordinator and worker", {"coordinator", "worker"} <= set(services), str(list(services)))
    coord, work = services.get("coordinator", {}), services.get("worker", {})

    # Image and build: one image, built from the repository root with deploy/Dockerfile.
    for name, svc in (("coordinator", coord), ("worker", work)):
        image = str(svc.get("image", ""))
        R.ok(f"compose: {name} uses image {IMAGE}", image.split(":")[0] == IMAGE, image)
        b = svc.get("build") or {}
        ctx = (DEPLOY / str(b.get("context", "."))).resolve()
        R.ok(
            f"compose: {name} builds from the repository root with deploy/Dockerfile",
            (ctx / "Cargo.toml").exists() and (ctx / str(b.get("dockerfile", "Dockerfile"))).resolve()
            == (DEPLOY / "Dockerfile").resolve(),
            f"context {ctx}, dockerfile {b.get('dockerfile')}",
        )

    # Coordinator: listen, db in a named volume.
    cargs = compose_shell_words(coord.get("command", []))
    COMMANDS.append(("compose coordinator", cargs[0], cargs[1:]))
    cport = port_of(flag(cargs, "--listen"))
    R.ok("compose: coordinator listens on all interfaces", str(flag(cargs, "--listen")).startswith("0.0.0.0:"), str(flag(cargs, "--listen")))
    db = flag(cargs, "--db")
    vols = coord.get("volumes") or []
    named = doc.get("volumes") or {}
    mount = None
    for v in vols:
        src, _, rest = str(v).partition(":")
        target = rest.split(":")[0]
        if db and PurePosixPath(db).parent == PurePosixPath(target):
            mount = (src, target)
    R.ok(
        "compose: coordinator's --db directory is a mounted volume",
        mount is not None,
        f"--db {db}, volumes {vols}",
    )
    if mount:
        R.ok(f"compose: volume {mount[0]!r} is a declared named volume", mount[0] in named, str(list(named)))
    hc = " ".join(map(str, (coord.get("healthcheck") or {}).get("test", [])))
    R.ok(
        "compose: coordinator healthcheck hits /healthz on its --listen port",
        f"127.0.0.1:{cport}/healthz" in hc,
        hc,
    )

    # Worker: scalable, self-registering.
    for key in ("container_name", "hostname", "ports"):
        R.ok(f"compose: worker has no fixed {key} (so --scale works)", key not in work, str(work.get(key)))
    raw = compose_shell_words(work.get("command", []))
    R.ok("compose: worker command is `sh -c SCRIPT`", len(raw) >= 3 and raw[0] == "sh" and raw[-2].startswith("-") and "c" in raw[-2], str(raw[:2]))
    script = raw[-1] if raw else ""
    R.ok(
        "compose: every `$` in the worker script is escaped as `$$` (the shell expands it, not compose)",
        "$" not in script.replace("$$", ""),
    )
    shell = script.replace("$$", "$")
    sh = shutil.which("sh")
    if sh:
        p = subprocess.run([sh, "-n", "-c", shell], capture_output=True, text=True)
        R.ok("compose: worker script parses (sh -n)", p.returncode == 0, p.stderr.strip())
    else:
        R.skip("compose: worker script parses (sh -n)", "no sh")
    m = re.search(r"exec\s+(worker\s+serve\b.*)", shell, re.S)
    wargs = shlex.split(m.group(1).replace("\\\n", " ")) if m else []
    R.ok("compose: worker script execs `worker serve`", bool(wargs))
    if wargs:
        COMMANDS.append(("compose worker", wargs[0], wargs[1:]))
    wport = port_of(flag(wargs, "--listen"))
    R.ok("compose: worker listens on all interfaces", str(flag(wargs, "--listen")).startswith("0.0.0.0:"))
    scheme, host, port = url_parts(flag(wargs, "--coordinator"))
    R.ok(
        "compose: worker registers with the coordinator service on its port",
        scheme == "http" and host == "coordinator" and port == cport,
        str(flag(wargs, "--coordinator")),
    )
    adv = flag(wargs, "--advertise-url") or ""
    R.ok(
        "compose: worker advertises a per-replica address on its --listen port",
        adv.startswith("http://$") and port_of(adv) == wport,
        adv,
    )
    R.ok("compose: worker exposes its port", str(wport) in [str(e) for e in work.get("expose", [])])
    hc = " ".join(map(str, (work.get("healthcheck") or {}).get("test", [])))
    R.ok("compose: worker healthcheck hits /healthz on its --listen port", f"127.0.0.1:{wport}/healthz" in hc, hc)
    R.ok(
        "compose: worker's PCO_HEALTH_PORT (image HEALTHCHECK) is its port",
        str((work.get("environment") or {}).get("PCO_HEALTH_PORT")) == str(wport),
    )
    grace = seconds(work.get("stop_grace_period"))
    R.ok(
        f"compose: worker stop_grace_period exceeds its {worker_drain(wargs):g} s shutdown drain",
        grace is not None and grace > worker_drain(wargs),
        str(work.get("stop_grace_period")),
    )
    grace = seconds(coord.get("stop_grace_period"))
    R.ok(
        f"compose: coordinator stop_grace_period exceeds its {COORDINATOR_SHUTDOWN_S} s search shutdown",
        grace is not None and grace > COORDINATOR_SHUTDOWN_S,
        str(coord.get("stop_grace_period")),
    )
    slots = flag(wargs, "--slots")
    cpus = (((work.get("deploy") or {}).get("resources") or {}).get("limits") or {}).get("cpus")
    R.ok("compose: worker CPU limit = --slots", cpus is not None and slots is not None and float(cpus) == float(slots), f"cpus {cpus}, slots {slots}")

    # Tokens: from the env files (the coordinator's three, the workers' two), never
    # --insecure beyond loopback. What a service receives is the keys of its env files'
    # committed examples plus its `environment`.
    example = DEPLOY / "tokens.env.example"
    wexample = DEPLOY / "worker-tokens.env.example"
    for name, svc, args, want_file, source in (
        ("coordinator", coord, cargs, "tokens.env", "compose coordinator"),
        ("worker", work, wargs, "worker-tokens.env", "compose worker"),
    ):
        files = [f if isinstance(f, str) else f.get("path") for f in (svc.get("env_file") or [])]
        R.ok(f"compose: {name} reads {want_file}", want_file in files, str(files))
        R.ok(f"compose: {name} is not --insecure", "--insecure" not in args)
        got: set[str] = set()
        for f in files:
            ex = DEPLOY / f"{f}.example"
            if R.ok(f"compose: {name}'s env file {f} has its example {rel(ex)}", ex.exists()):
                got |= set(env_file_values(ex)) & set(SECRET_KEYS)
        env = svc.get("environment") or {}
        names = set(env) if isinstance(env, dict) else {str(e).partition("=")[0] for e in env}
        got |= names & set(SECRET_KEYS)
        token_keys_check("compose", name, got, "env_file and environment")
        TOKEN_ENV[source] = got
    R.ok("compose: tokens.env.example sits beside it", example.exists())
    R.ok("compose: worker-tokens.env.example sits beside it", wexample.exists())
    if example.exists() and wexample.exists():
        keys, wkeys = set(env_file_values(example)), set(env_file_values(wexample))
        R.ok(f"tokens.env.example has keys {', '.join(SECRET_KEYS)}", set(SECRET_KEYS) <= keys, str(sorted(keys)))
        R.ok("worker-tokens.env.example is tokens.env.example without PCO_TOKEN (same other keys)", wkeys == keys - set(WORKER_FORBIDDEN), f"{sorted(wkeys)} vs {sorted(keys)}")
    ignored = (DEPLOY / ".gitignore").read_text(encoding="utf-8").split() if (DEPLOY / ".gitignore").exists() else []
    R.ok("deploy/.gitignore ignores tokens.env", "tokens.env" in ignored)
    R.ok("deploy/.gitignore ignores worker-tokens.env", "worker-tokens.env" in ignored)


@section("docker compose config")
def check_compose_config() -> None:
    """`docker compose config` (Compose v2) validates the file against the Compose
    specification without a daemon, when the plugin is installed."""
    docker = shutil.which("docker")
    v = subprocess.run([docker, "compose", "version", "--short"], capture_output=True, text=True) if docker else None
    if v is None or v.returncode != 0 or not v.stdout.strip()[:1].isdigit() or int(v.stdout.strip().lstrip("v").split(".")[0]) < 2:
        R.skip("compose: `docker compose config` validates it", "Docker Compose v2 is not installed")
        return
    with tempfile.TemporaryDirectory(prefix="pco-compose-") as t:
        d = Path(t) / "deploy"
        d.mkdir()
        shutil.copy(DEPLOY / "docker-compose.yml", d)
        shutil.copy(DEPLOY / "Dockerfile", d)
        shutil.copy(DEPLOY / "tokens.env.example", d / "tokens.env")
        shutil.copy(DEPLOY / "worker-tokens.env.example", d / "worker-tokens.env")
        p = subprocess.run([docker, "compose", "-f", str(d / "docker-compose.yml"), "config", "-q"], capture_output=True, text=True, timeout=60)
        R.ok(f"compose: `docker compose config` ({v.stdout.strip()}) validates it", p.returncode == 0, (p.stdout + p.stderr).strip()[:500])


K8S = DEPLOY / "k8s"


def kustomization(dir_: Path) -> dict:
    return load_all(dir_ / "kustomization.yaml")[0]


def containers(obj: dict) -> list[dict]:
    return ((obj.get("spec") or {}).get("template") or {}).get("spec", {}).get("containers", [])


def pod_labels(obj: dict) -> dict:
    return ((obj.get("spec") or {}).get("template") or {}).get("metadata", {}).get("labels", {})


def resolve_port(container: dict, port) -> int | None:
    if isinstance(port, int):
        return port
    for p in container.get("ports", []):
        if p.get("name") == port:
            return p.get("containerPort")
    return None


def probe_check(where: str, container: dict, listen_port: int | None, kinds: tuple[str, ...]) -> None:
    for kind in kinds:
        probe = container.get(kind)
        get = (probe or {}).get("httpGet") or {}
        R.ok(
            f"k8s: {where} {kind} GET /healthz on the --listen port {listen_port}",
            get.get("path") == "/healthz" and resolve_port(container, get.get("port")) == listen_port,
            str(get),
        )


def secret_refs(container: dict) -> dict[str, tuple[str, str]]:
    out = {}
    for e in container.get("env", []):
        ref = ((e.get("valueFrom") or {}).get("secretKeyRef")) or {}
        if ref:
            out[e["name"]] = (ref.get("name"), ref.get("key"))
    return out


def k8s_token_keys(pod: dict, container: dict) -> set[str]:
    """The token variables a container can get: env entries named after one or reading one
    from a Secret, envFrom a pco-tokens Secret (all of its keys), and a mounted volume of it
    (its items, else all keys)."""
    def ours(name) -> bool:
        return str(name or "").startswith("pco-tokens")

    got = set()
    for e in container.get("env", []):
        if e.get("name") in SECRET_KEYS:
            got.add(e["name"])
        ref = ((e.get("valueFrom") or {}).get("secretKeyRef")) or {}
        if ref.get("key") in SECRET_KEYS:
            got.add(ref["key"])
    for e in container.get("envFrom", []):
        if "secretRef" in e and ours(e["secretRef"].get("name")):
            got |= set(SECRET_KEYS)
    mounted = {m.get("name") for m in container.get("volumeMounts", [])}
    for v in pod.get("volumes", []):
        if v.get("name") not in mounted:
            continue
        sources = [v["secret"] | {"name": v["secret"].get("secretName")}] if "secret" in v else [
            src["secret"] for src in (v.get("projected") or {}).get("sources", []) if "secret" in src
        ]
        for src in sources:
            if ours(src.get("name")):
                items = [i.get("key") for i in src.get("items", [])]
                got |= set(items) & set(SECRET_KEYS) if items else set(SECRET_KEYS)
    return got


@section("Kubernetes base")
def check_k8s_base() -> dict:
    base = K8S / "base"
    kz = kustomization(base)
    listed = kz.get("resources", [])
    for r in listed:
        R.ok(f"k8s base: resource {r} exists", (base / r).exists())
    on_disk = sorted(p.name for p in base.glob("*.yaml") if p.name != "kustomization.yaml")
    R.ok("k8s base: every manifest is listed in kustomization.yaml", sorted(listed) == on_disk, f"listed {listed}, on disk {on_disk}")
    R.ok("k8s base: no namespace (the overlay sets it)", "namespace" not in kz)
    objs: dict[tuple[str, str], dict] = {}
    for r in listed:
        for d in load_all(base / r):
            name = d.get("metadata", {}).get("name")
            R.ok(f"k8s base: {d.get('kind')}/{name} carries no namespace", "namespace" not in d.get("metadata", {}))
            objs[(d.get("kind"), name)] = d
    sts = [o for (k, _), o in objs.items() if k == "StatefulSet"]
    deps = [o for (k, _), o in objs.items() if k == "Deployment"]
    svcs = {n: o for (k, n), o in objs.items() if k == "Service"}
    hpas = [o for (k, _), o in objs.items() if k == "HorizontalPodAutoscaler"]
    R.ok("k8s base: one StatefulSet (coordinator), one Deployment (workers), one HPA", len(sts) == 1 and len(deps) == 1 and len(hpas) == 1)
    info: dict = {"objects": objs}
    if not (sts and deps and hpas):
        return info
    coord, work, hpa = sts[0], deps[0], hpas[0]
    info.update(coordinator=coord, worker=work)

    # Workload shape common to both.
    for label, obj in (("coordinator", coord), ("worker", work)):
        sel = obj["spec"].get("selector", {}).get("matchLabels", {})
        R.ok(f"k8s: {label} selector matches its pod labels", bool(sel) and all(pod_labels(obj).get(k) == v for k, v in sel.items()))
        cs = containers(obj)
        R.ok(f"k8s: {label} has one container", len(cs) == 1)
        c = cs[0]
        R.ok(f"k8s: {label} image is {IMAGE} (the overlay sets registry and tag)", c.get("image", "").split(":")[0] == IMAGE, c.get("image"))
        pod = obj["spec"]["template"]["spec"]
        sc = pod.get("securityContext", {})
        R.ok(f"k8s: {label} runs as non-root uid {UID}", sc.get("runAsNonRoot") is True and sc.get("runAsUser") == UID, str(sc))
        csc = c.get("securityContext", {})
        R.ok(
            f"k8s: {label} container: no privilege escalation, read-only root, no capabilities",
            csc.get("allowPrivilegeEscalation") is False and csc.get("readOnlyRootFilesystem") is True and csc.get("capabilities", {}).get("drop") == ["ALL"],
        )
        refs = secret_refs(c)
        for key in COORDINATOR_KEYS if label == "coordinator" else WORKER_KEYS:
            R.ok(f"k8s: {label} env {key} from Secret pco-tokens/{key}", refs.get(key) == ("pco-tokens", key), str(refs.get(key)))
        got = k8s_token_keys(obj["spec"]["template"]["spec"], c)
        token_keys_check("k8s", label, got, "env, envFrom, Secret volumes")
        TOKEN_ENV[f"k8s {label}"] = got
        args = c.get("args", [])
        R.ok(f"k8s: {label} is not --insecure", "--insecure" not in args + c.get("command", []))
        COMMANDS.append((f"k8s {label}", c.get("command", [""])[0], args))

    # Coordinator: one replica, the claim mounted where --db points, probes, Services.
    cspec, c = coord["spec"], containers(coord)[0]
    R.ok("k8s: coordinator StatefulSet has exactly 1 replica (one coordinator per database)", cspec.get("replicas") == 1, str(cspec.get("replicas")))
    R.ok("k8s: coordinator command is `coordinator serve`", c.get("command") == ["coordinator"] and c.get("args", [None])[0] == "serve")
    args = c.get("args", [])
    cport = port_of(flag(args, "--listen"))
    R.ok("k8s: coordinator listens on all interfaces", str(flag(args, "--listen")).startswith("0.0.0.0:"))
    R.ok("k8s: coordinator containerPort = --listen port", cport in [p.get("containerPort") for p in c.get("ports", [])], str(c.get("ports")))
    probe_check("coordinator", c, cport, ("readinessProbe", "livenessProbe", "startupProbe"))
    db = flag(args, "--db")
    claims = {t["metadata"]["name"]: t for t in cspec.get("volumeClaimTemplates", [])}
    mounts = {m["mountPath"]: m["name"] for m in c.get("volumeMounts", [])}
    db_dir = str(PurePosixPath(db).parent) if db else None
    R.ok(f"k8s: coordinator --db {db} lies in a mounted volume", db_dir in mounts, str(mounts))
    claim = claims.get(mounts.get(db_dir, ""))
    R.ok("k8s: that volume is the StatefulSet's volumeClaimTemplate (a PVC)", claim is not None, f"claims {list(claims)}")
    if claim:
        R.ok("k8s: the claim is ReadWriteOnce with a storage request", claim["spec"].get("accessModes") == ["ReadWriteOnce"] and "storage" in claim["spec"].get("resources", {}).get("requests", {}))
    R.ok("k8s: coordinator pod fsGroup lets uid 10001 write the claim", coord["spec"]["template"]["spec"].get("securityContext", {}).get("fsGroup") == UID)
    grace = coord["spec"]["template"]["spec"].get("terminationGracePeriodSeconds", 30)
    R.ok(f"k8s: coordinator grace period exceeds its {COORDINATOR_SHUTDOWN_S} s search shutdown", grace > COORDINATOR_SHUTDOWN_S, str(grace))
    governing = svcs.get(cspec.get("serviceName"))
    R.ok(
        "k8s: StatefulSet serviceName is a headless Service",
        governing is not None and governing["spec"].get("clusterIP") == "None",
        str(cspec.get("serviceName")),
    )
    for name, svc in svcs.items():
        sel = svc["spec"].get("selector", {})
        target = coord if all(pod_labels(coord).get(k) == v for k, v in sel.items()) else None
        R.ok(f"k8s: Service {name} selects the coordinator pod", bool(sel) and target is not None, str(sel))
        for p in svc["spec"].get("ports", []):
            R.ok(f"k8s: Service {name} port {p.get('port')} reaches the --listen port", resolve_port(c, p.get("targetPort", p.get("port"))) == cport, str(p))

    # Workers: registration through the coordinator Service, pod IP, CPU = slots, probes.
    w = containers(work)[0]
    wargs = w.get("args", [])
    R.ok("k8s: worker command is `worker serve`", w.get("command") == ["worker"] and wargs[:1] == ["serve"])
    wport = port_of(flag(wargs, "--listen"))
    R.ok("k8s: worker listens on all interfaces", str(flag(wargs, "--listen")).startswith("0.0.0.0:"))
    R.ok("k8s: worker containerPort = --listen port", wport in [p.get("containerPort") for p in w.get("ports", [])])
    probe_check("worker", w, wport, ("readinessProbe", "livenessProbe"))
    scheme, host, port = url_parts(flag(wargs, "--coordinator"))
    api = svcs.get(host or "")
    R.ok(
        "k8s: worker --coordinator is the coordinator's ClusterIP Service and port",
        scheme == "http" and api is not None and api["spec"].get("clusterIP") != "None" and port in [p.get("port") for p in api["spec"].get("ports", [])],
        str(flag(wargs, "--coordinator")),
    )
    env = {e["name"]: e for e in w.get("env", [])}
    R.ok(
        "k8s: worker POD_IP from the downward API (status.podIP)",
        env.get("POD_IP", {}).get("valueFrom", {}).get("fieldRef", {}).get("fieldPath") == "status.podIP",
    )
    adv = flag(wargs, "--advertise-url") or ""
    R.ok("k8s: worker --advertise-url is http://$(POD_IP):<--listen port>", adv == f"http://$(POD_IP):{wport}", adv)
    R.ok("k8s: POD_IP is defined before it is used ($(VAR) needs an earlier env entry)", list(env).index("POD_IP") == 0 if "POD_IP" in env else False)
    res = w.get("resources", {})
    slots = flag(wargs, "--slots")
    req, lim = cpu_quantity(res.get("requests", {}).get("cpu")), cpu_quantity(res.get("limits", {}).get("cpu"))
    R.ok("k8s: worker CPU request = limit = --slots", slots is not None and req == lim == float(slots), f"request {req}, limit {lim}, slots {slots}")
    R.ok("k8s: worker memory request and limit set", "memory" in res.get("requests", {}) and "memory" in res.get("limits", {}))
    grace = work["spec"]["template"]["spec"].get("terminationGracePeriodSeconds", 30)
    R.ok(f"k8s: worker grace period exceeds its {worker_drain(wargs):g} s shutdown drain", grace > worker_drain(wargs), str(grace))

    # HPA.
    ref = hpa["spec"].get("scaleTargetRef", {})
    R.ok(
        "k8s: HPA scales the worker Deployment",
        ref.get("kind") == "Deployment" and ref.get("name") == work["metadata"]["name"] and ref.get("apiVersion") == "apps/v1",
        str(ref),
    )
    R.ok("k8s: HPA is autoscaling/v2 on CPU utilization", hpa.get("apiVersion") == "autoscaling/v2" and any(m.get("type") == "Resource" and m["resource"]["name"] == "cpu" for m in hpa["spec"].get("metrics", [])))
    R.ok("k8s: HPA 1 <= minReplicas <= maxReplicas", 1 <= hpa["spec"].get("minReplicas", 1) <= hpa["spec"].get("maxReplicas", 0))
    return info


@section("Kubernetes overlay")
def check_k8s_overlay(base_info: dict | None) -> None:
    base_info = base_info or {}
    objs = base_info.get("objects", {})
    for overlay in sorted(p for p in (K8S / "overlays").iterdir() if p.is_dir()):
        name = f"k8s overlay {overlay.name}"
        kz = kustomization(overlay)
        for r in kz.get("resources", []):
            p = overlay / r
            R.ok(f"{name}: resource {r} exists", (p / "kustomization.yaml").exists() if p.is_dir() else p.exists())
        ns = kz.get("namespace")
        R.ok(f"{name}: sets a namespace", bool(ns))
        nss = [d for r in kz.get("resources", []) if (overlay / r).is_file() for d in load_all(overlay / r) if d.get("kind") == "Namespace"]
        if nss:
            R.ok(f"{name}: its Namespace resource is the namespace it sets", nss[0]["metadata"]["name"] == ns)
        images = {i.get("name"): i for i in kz.get("images", [])}
        R.ok(f"{name}: sets the image {IMAGE} with a tag", IMAGE in images and bool(images[IMAGE].get("newTag")), str(images))
        deployments = {n for (k, n) in objs if k == "Deployment"}
        for r in kz.get("replicas", []):
            R.ok(f"{name}: replicas for existing Deployment {r.get('name')}", r.get("name") in deployments)
        for p in kz.get("patches", []):
            t = p.get("target", {})
            R.ok(f"{name}: patch target {t.get('kind')}/{t.get('name')} exists in the base", (t.get("kind"), t.get("name")) in objs)
        gens = {g["name"]: g for g in kz.get("secretGenerator", [])}
        R.ok(f"{name}: generates the Secret pco-tokens", "pco-tokens" in gens, str(list(gens)))
        for g in gens.values():
            for f in g.get("envs", []):
                path = overlay / f
                if R.ok(f"{name}: secretGenerator env file {f} exists", path.exists()):
                    vals = env_file_values(path)
                    R.ok(f"{name}: {f} has keys {', '.join(SECRET_KEYS)}", all(k in vals for k in SECRET_KEYS), str(list(vals)))
                    if f.endswith(".example"):
                        R.ok(f"{name}: {f} holds no token (empty values)", all(v == "" for v in vals.values()))
            R.ok(f"{name}: no literal token in the kustomization", not g.get("literals"))
        check_k8s_build(overlay, name)


def kustomize_command(overlay: Path) -> list[str] | None:
    if shutil.which("kustomize"):
        return ["kustomize", "build", str(overlay)]
    if shutil.which("kubectl"):
        return ["kubectl", "kustomize", str(overlay)]
    return None


def check_k8s_build(overlay: Path, name: str) -> None:
    cmd = kustomize_command(overlay)
    if cmd is None:
        R.skip(f"{name}: kustomize build", "neither kustomize nor kubectl is installed")
        return
    p = subprocess.run(cmd, capture_output=True, text=True, timeout=120)
    if not R.ok(f"{name}: `{' '.join(cmd[:2])}` builds it", p.returncode == 0, p.stderr.strip()[:500]):
        return
    docs = [d for d in yaml.safe_load_all(p.stdout) if d]
    kz = kustomization(overlay)
    ns = kz.get("namespace")
    namespaced = [d for d in docs if d["kind"] != "Namespace"]
    R.ok(f"{name} (built): every object in namespace {ns}", all(d["metadata"].get("namespace") == ns for d in namespaced))
    secrets = [d for d in docs if d["kind"] == "Secret"]
    R.ok(f"{name} (built): one generated Secret pco-tokens-<hash>", len(secrets) == 1 and secrets[0]["metadata"]["name"].startswith("pco-tokens-"))
    if not secrets:
        return
    sname = secrets[0]["metadata"]["name"]
    R.ok(f"{name} (built): the Secret has the keys {', '.join(SECRET_KEYS)}", set(SECRET_KEYS) <= set((secrets[0].get("data") or {})))
    image = kz.get("images", [{}])[0]
    want = f"{image.get('newName', IMAGE)}:{image.get('newTag')}"
    for d in docs:
        if d["kind"] not in ("StatefulSet", "Deployment"):
            continue
        for c in containers(d):
            refs = {n for n, _ in secret_refs(c).values()}
            R.ok(f"{name} (built): {d['kind']}/{d['metadata']['name']} reads the generated Secret", refs == {sname}, str(refs))
            R.ok(f"{name} (built): {d['kind']}/{d['metadata']['name']} image {want}", c.get("image") == want, c.get("image"))
            role = "coordinator" if d["kind"] == "StatefulSet" else "worker"
            token_keys_check(f"{name} (built) {d['kind']}/{d['metadata']['name']}", role, k8s_token_keys(d["spec"]["template"]["spec"], c), "env, envFrom, Secret volumes")
    reps = {r["name"]: r["count"] for r in kz.get("replicas", [])}
    for d in docs:
        if d["kind"] == "Deployment" and d["metadata"]["name"] in reps:
            R.ok(f"{name} (built): Deployment/{d['metadata']['name']} replicas {reps[d['metadata']['name']]}", d["spec"].get("replicas") == reps[d["metadata"]["name"]])
    for d in docs:
        if d["kind"] == "HorizontalPodAutoscaler":
            R.ok(f"{name} (built): HPA bounds consistent", 1 <= d["spec"]["minReplicas"] <= d["spec"]["maxReplicas"])
            for dn, count in reps.items():
                if d["spec"]["scaleTargetRef"]["name"] == dn:
                    R.ok(f"{name} (built): starting replicas of {dn} = HPA minReplicas", count == d["spec"]["minReplicas"], f"{count} vs {d['spec']['minReplicas']}")


# ---------------------------------------------------------------------------------------
# systemd


def parse_unit(path: Path) -> dict[str, dict[str, list[str]]]:
    """[Section] -> key -> values (systemd allows repeated keys); joins `\\` continuations."""
    out: dict[str, dict[str, list[str]]] = {}
    sect = None
    buf = ""
    for raw in path.read_text(encoding="utf-8").splitlines():
        line = raw.strip()
        if not buf and (not line or line[0] in "#;"):
            continue
        if line.endswith("\\"):
            buf += line[:-1] + " "
            continue
        line, buf = buf + line, ""
        if line.startswith("[") and line.endswith("]"):
            sect = line[1:-1]
            out.setdefault(sect, {})
            continue
        if sect is None or "=" not in line:
            raise ValueError(f"{path.name}: cannot parse line {raw!r}")
        k, _, v = line.partition("=")
        out[sect].setdefault(k.strip(), []).append(v.strip())
    return out


def last(unit: dict, sect: str, key: str) -> str | None:
    v = unit.get(sect, {}).get(key)
    return v[-1] if v else None


def unit_env(unit: dict) -> dict[str, str]:
    env = {}
    for e in unit.get("Service", {}).get("Environment", []):
        for word in shlex.split(e):
            k, _, v = word.partition("=")
            env[k] = v
    return env


def expand_exec(cmdline: str, env: dict[str, str], instance: str) -> list[str]:
    """ExecStart as the process would see it with the unit's defaults: ${VAR} one word,
    $VAR split on whitespace, %i the instance, %S /var/lib, %H a host name."""
    def spec(s: str) -> str:
        return s.replace("%i", instance).replace("%S", "/var/lib").replace("%H", "host.example")

    env = {k: spec(v) for k, v in env.items()}
    words = []
    for w in shlex.split(spec(cmdline)):
        if re.fullmatch(r"\$\w+", w):
            words += env.get(w[1:], "").split()
            continue
        words.append(re.sub(r"\$\{(\w+)\}", lambda m: env.get(m.group(1), ""), w))
    return words


# The committed example of each file the units read (what an installation puts there).
UNIT_ENV_EXAMPLES = {
    "/etc/pco/tokens": DEPLOY / "tokens.env.example",
    "/etc/pco/worker-tokens": DEPLOY / "worker-tokens.env.example",
    "/etc/pco/coordinator.env": DEPLOY / "systemd/coordinator.env.example",
    "/etc/pco/worker.env": DEPLOY / "systemd/worker.env.example",
}


def unit_token_keys(unit: dict) -> tuple[set[str], set[str]]:
    """(token variables the process gets, UnsetEnvironment names): Environment= and the
    examples of its EnvironmentFile= files, minus UnsetEnvironment= (applied last)."""
    svc = unit.get("Service", {})
    got = set(unit_env(unit)) & set(SECRET_KEYS)
    for f in svc.get("EnvironmentFile", []):
        ex = UNIT_ENV_EXAMPLES.get(f.lstrip("-"))
        if ex is not None and ex.exists():
            got |= set(env_file_values(ex)) & set(SECRET_KEYS)
    unset = {w for e in svc.get("UnsetEnvironment", []) for w in shlex.split(e) if "=" not in w}
    return got - unset, unset


@section("systemd units")
def check_systemd_units() -> None:
    sd = DEPLOY / "systemd"
    coord_path, work_path = sd / "pco-coordinator.service", sd / "pco-worker@.service"
    R.ok("systemd: pco-coordinator.service and pco-worker@.service exist", coord_path.exists() and work_path.exists())
    for path, binary, instance, drain in ((coord_path, "coordinator", "", COORDINATOR_SHUTDOWN_S), (work_path, "worker", "8081", WORKER_SHUTDOWN_S)):
        u = parse_unit(path)
        n = path.name
        svc = u.get("Service", {})
        execs = svc.get("ExecStart", [])
        R.ok(f"systemd {n}: one ExecStart", len(execs) == 1, str(execs))
        words = expand_exec(execs[0], unit_env(u), instance) if execs else []
        if binary == "worker":
            drain = worker_drain(words)
        R.ok(f"systemd {n}: ExecStart runs /usr/local/bin/{binary} serve", words[:2] == [f"/usr/local/bin/{binary}", "serve"], str(words[:2]))
        COMMANDS.append((f"systemd {n}", binary, words[1:]))
        # The coordinator reads /etc/pco/tokens (all three); a worker /etc/pco/worker-tokens
        # (no PCO_TOKEN), never the coordinator's file.
        tokens_file = "/etc/pco/tokens" if binary == "coordinator" else "/etc/pco/worker-tokens"
        files = svc.get("EnvironmentFile", [])
        R.ok(f"systemd {n}: EnvironmentFile={tokens_file} (required, no '-')", tokens_file in files)
        for f in files:
            if not f.startswith("-"):
                R.ok(f"systemd {n}: required EnvironmentFile={f} has a committed example", f in UNIT_ENV_EXAMPLES and UNIT_ENV_EXAMPLES[f].exists())
        got, unset = unit_token_keys(u)
        token_keys_check(f"systemd {n}", binary, got, "Environment=, EnvironmentFile= examples, UnsetEnvironment=")
        TOKEN_ENV[f"systemd {n}"] = got
        if binary == "worker":
            R.ok(f"systemd {n}: does not read /etc/pco/tokens (the coordinator's file, with PCO_TOKEN)", not any(f.lstrip("-") == "/etc/pco/tokens" for f in files), str(files))
            R.ok(f"systemd {n}: UnsetEnvironment=PCO_TOKEN (a misplaced copy of the coordinator's file gives it none)", set(WORKER_FORBIDDEN) <= unset, str(sorted(unset)))
        R.ok(f"systemd {n}: DynamicUser=yes or a dedicated User=", last(u, "Service", "DynamicUser") == "yes" or bool(last(u, "Service", "User")))
        R.ok(f"systemd {n}: ProtectSystem=strict", last(u, "Service", "ProtectSystem") == "strict")
        R.ok(f"systemd {n}: NoNewPrivileges=yes", last(u, "Service", "NoNewPrivileges") == "yes")
        R.ok(f"systemd {n}: Restart=on-failure", last(u, "Service", "Restart") == "on-failure")
        R.ok(f"systemd {n}: KillSignal=SIGTERM", last(u, "Service", "KillSignal") == "SIGTERM")
        t = seconds(last(u, "Service", "TimeoutStopSec"))
        R.ok(f"systemd {n}: TimeoutStopSec exceeds the {drain:g} s graceful shutdown", t is not None and t > drain, str(t))
        R.ok(f"systemd {n}: not --insecure", "--insecure" not in words)
        R.ok(f"systemd {n}: [Install] WantedBy=multi-user.target", "multi-user.target" in u.get("Install", {}).get("WantedBy", []))
        if binary == "coordinator":
            state = last(u, "Service", "StateDirectory")
            db = flag(words, "--db")
            R.ok(f"systemd {n}: --db {db} lies in StateDirectory={state} (%S/{state})", bool(state) and db is not None and PurePosixPath(db).parent == PurePosixPath("/var/lib") / str(state), str(db))
        else:
            R.ok(f"systemd {n}: a template (instance = port)", n.endswith("@.service"))
            listen = flag(words, "--listen")
            R.ok(f"systemd {n}: --listen and --advertise-url use the instance port", port_of(listen) == 8081 and port_of(flag(words, "--advertise-url")) == 8081, f"{listen} {flag(words, '--advertise-url')}")
            R.ok(f"systemd {n}: registers with --coordinator", url_parts(flag(words, "--coordinator"))[0] == "http")
    check_systemd_static_workers()


def check_systemd_static_workers() -> None:
    """A static worker (`--worker URL` in the coordinator's example options) must accept the
    bearer derived for exactly that URL: the worker unit's --advertise-url with the example
    PCO_ADVERTISE_HOST, or a --public-url of the example PCO_WORKER_ARGS."""
    sd = DEPLOY / "systemd"
    cex, wex = sd / "coordinator.env.example", sd / "worker.env.example"
    if not (cex.exists() and wex.exists()):
        R.fail("systemd: coordinator.env.example and worker.env.example exist", "missing")
        return
    statics = []
    for v in commented_values(cex).get("PCO_COORDINATOR_ARGS", []) + [env_file_values(cex).get("PCO_COORDINATOR_ARGS", "")]:
        words = shlex.split(v)
        statics += [words[i + 1] for i, w in enumerate(words[:-1]) if w == "--worker"]
    u = parse_unit(sd / "pco-worker@.service")
    execs = u.get("Service", {}).get("ExecStart", [])
    wenv = unit_env(u)
    examples = commented_values(wex)
    hosts = examples.get("PCO_ADVERTISE_HOST", []) + [env_file_values(wex).get("PCO_ADVERTISE_HOST", wenv.get("PCO_ADVERTISE_HOST", ""))]
    worker_args = examples.get("PCO_WORKER_ARGS", []) + [env_file_values(wex).get("PCO_WORKER_ARGS", "")]
    served = set()
    for url in statics:
        port = str(port_of(url.split("//", 1)[-1].split("/", 1)[0]) or 8081)
        for host in hosts:
            for extra in worker_args:
                env = dict(wenv, PCO_ADVERTISE_HOST=host, PCO_WORKER_ARGS=extra)
                words = expand_exec(execs[0], env, port) if execs else []
                served |= {normalise_url(words[i + 1]) for i, w in enumerate(words[:-1]) if w in ("--advertise-url", "--public-url")}
    R.ok("systemd: the examples name at least one static --worker URL", bool(statics), str(statics))
    for url in statics:
        R.ok(
            f"systemd: static --worker {url} is a URL the worker unit accepts the derived bearer for (--advertise-url or --public-url)",
            normalise_url(url) in served,
            str(sorted(served)),
        )


def systemd_root(tmp: Path) -> Path:
    """A scratch root: the host's system units (for sysinit.target and friends), ours in
    /etc/systemd/system, executable stubs at /usr/local/bin/{worker,coordinator}."""
    root = tmp / "root"
    src = next((p for p in (Path("/usr/lib/systemd/system"), Path("/lib/systemd/system")) if p.is_dir()), None)
    dst = root / "usr/lib/systemd/system"
    dst.parent.mkdir(parents=True)
    if src:
        shutil.copytree(src, dst, symlinks=True)
    else:
        dst.mkdir()
    (root / "etc/systemd/system").mkdir(parents=True)
    for unit in (DEPLOY / "systemd").glob("*.service"):
        shutil.copy(unit, root / "etc/systemd/system" / unit.name)
    (root / "usr/local/bin").mkdir(parents=True)
    for b in ("worker", "coordinator"):
        stub = root / "usr/local/bin" / b
        stub.write_text("#!/bin/sh\nexit 0\n")
        stub.chmod(0o755)
    return root


@section("systemd-analyze")
def check_systemd_analyze() -> None:
    exe = shutil.which("systemd-analyze")
    if not exe:
        R.skip("systemd: systemd-analyze verify", "systemd-analyze is not installed (apt-get install systemd provides it)")
        R.skip("systemd: systemd-analyze security", "systemd-analyze is not installed")
        return
    units = ["pco-coordinator.service", "pco-worker@8081.service"]
    with tempfile.TemporaryDirectory(prefix="pco-units-") as t:
        root = systemd_root(Path(t))
        # verify prints warnings (unknown keys, bad values) yet exits 0: any output fails.
        p = subprocess.run([exe, "verify", "--man=no", f"--root={root}", *units], capture_output=True, text=True, timeout=120)
        out = (p.stdout + p.stderr).strip()
        R.ok(f"systemd: `systemd-analyze verify` {' '.join(units)} is clean", p.returncode == 0 and not out, out[:800])
        # The check must have teeth here: a misspelt key in a copy must be reported.
        broken = root / "etc/systemd/system/pco-broken-selftest.service"
        broken.write_text((DEPLOY / "systemd/pco-coordinator.service").read_text().replace("Restart=on-failure", "Restrat=on-failure"))
        p = subprocess.run([exe, "verify", "--man=no", f"--root={root}", broken.name], capture_output=True, text=True, timeout=120)
        R.ok("systemd: verify reports a misspelt key (self-test of this check)", "Restrat" in p.stdout + p.stderr, (p.stdout + p.stderr).strip()[:300])
        broken.unlink()
        # Exposure score (0 best .. 10 worst); 2.0 is well inside systemd's "OK".
        p = subprocess.run([exe, "security", "--offline=yes", f"--root={root}", "--threshold=20", "--no-pager", *units], capture_output=True, text=True, timeout=120)
        scores = re.findall(r"Overall exposure level for (\S+): ([\d.]+)", p.stdout)
        if p.returncode != 0 and not scores and "offline" in (p.stderr or ""):
            R.skip("systemd: exposure score <= 2.0", f"this systemd-analyze has no --offline: {p.stderr.strip()[:200]}")
        else:
            R.ok("systemd: `systemd-analyze security --offline` exposure <= 2.0", p.returncode == 0 and len(scores) == len(units), f"{scores} {p.stderr.strip()[:300]}")


# ---------------------------------------------------------------------------------------
# Flags against the real binaries


def binary_dir() -> Path | None:
    env = os.environ.get("PCO_BIN_DIR")
    candidates = [Path(env)] if env else [ROOT / "target/release", ROOT / "target/debug"]
    for d in candidates:
        if (d / "worker").is_file() and (d / "coordinator").is_file():
            return d
    return None


@section("flags exist in the binaries")
def check_flags() -> None:
    d = binary_dir()
    if d is None:
        R.skip("flags: every flag used exists in `serve --help`", "no built worker and coordinator (set PCO_BIN_DIR or build target/release)")
        return
    helps = {}
    for b in ("worker", "coordinator"):
        p = subprocess.run([str(d / b), "serve", "--help"], capture_output=True, text=True, timeout=60)
        helps[b] = set(re.findall(r"(--[a-z0-9][a-z0-9-]*)", p.stdout))
        R.ok(f"flags: {rel(d / b)} serve --help runs", p.returncode == 0 and "--listen" in helps[b], p.stderr.strip()[:200])
    for source, binary, args in COMMANDS:
        binary = PurePosixPath(binary).name
        if binary not in helps:
            R.fail(f"flags: {source} runs a known binary", binary)
            continue
        used = sorted({a.split("=")[0] for a in args if a.startswith("--")})
        unknown = [f for f in used if f not in helps[binary]]
        R.ok(f"flags: {source} ({binary} {' '.join(used)})", not unknown, f"not in `{binary} serve --help`: {unknown}")


# ---------------------------------------------------------------------------------------
# Secrets and docs


def deploy_files() -> list[Path] | None:
    """Files under deploy/ that git would commit (tracked, or untracked and not ignored);
    None outside a git work tree."""
    if not shutil.which("git"):
        return None
    p = subprocess.run(
        ["git", "-C", str(ROOT), "ls-files", "-z", "--cached", "--others", "--exclude-standard", "--", "deploy"],
        capture_output=True, text=True,
    )
    if p.returncode != 0:
        return None
    return [ROOT / f for f in p.stdout.split("\0") if f and (ROOT / f).is_file()]


@section("no token committed")
def check_no_tokens() -> None:
    examples = sorted(DEPLOY.rglob("*.example"))
    for p in examples:
        vals = env_file_values(p)
        toks = {k: v for k, v in vals.items() if k in SECRET_KEYS}
        if toks:
            R.ok(f"{rel(p)}: token values are empty placeholders", all(v == "" for v in toks.values()), str(list(toks)))
    files = deploy_files()
    if files is None:
        R.skip("no token file would be committed", "not a git work tree")
        files = [p for p in DEPLOY.rglob("*") if p.is_file() and p.name not in TOKEN_FILES]
    else:
        real = [rel(p) for p in files if p.name in TOKEN_FILES]
        R.ok(f"no token file ({', '.join(TOKEN_FILES)}) would be committed (git ignores them)", not real, str(real))
    pattern = re.compile(r"(PCO_(?:WORKER_|REGISTER_)?TOKEN)\s*[=:]\s*['\"]?([A-Za-z0-9+/_-]{16,})")
    hits = []
    for p in files:
        if "__pycache__" in p.parts:
            continue
        for m in pattern.finditer(p.read_text(encoding="utf-8", errors="replace")):
            hits.append(f"{rel(p)}: {m.group(1)}")
    R.ok("no token-like literal assigned to PCO_TOKEN / PCO_REGISTER_TOKEN / PCO_WORKER_TOKEN in deploy/", not hits, str(hits))


# ---------------------------------------------------------------------------------------
# Smoke: the manifests' own command lines, run for real on loopback


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def http_get(url: str, token: str | None = None, timeout: float = 3.0, method: str = "GET", body: dict | None = None) -> tuple[int, str]:
    headers = {"Authorization": f"Bearer {token}"} if token else {}
    data = None
    if body is not None:
        data = json.dumps(body).encode()
        headers["Content-Type"] = "application/json"
    req = urllib.request.Request(url, data=data, headers=headers, method=method)
    try:
        with urllib.request.urlopen(req, timeout=timeout) as r:
            return r.status, r.read().decode()
    except urllib.error.HTTPError as e:
        return e.code, e.read().decode()
    except OSError as e:
        return 0, str(e)


def wait_line(proc: subprocess.Popen, prefix: str, timeout: float) -> str | None:
    """The first stdout line starting with prefix, within timeout seconds."""
    lines: queue.Queue = queue.Queue()

    def pump():
        for line in proc.stdout:
            lines.put(line)
        lines.put(None)

    threading.Thread(target=pump, daemon=True).start()
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        try:
            line = lines.get(timeout=max(0.0, deadline - time.monotonic()))
        except queue.Empty:
            return None
        if line is None:
            return None
        if line.startswith(prefix):
            return line.strip()
    return None


def localise(args: list[str], port: int, coordinator: str) -> list[str]:
    """A worker command line of a manifest, moved to loopback: listen and advertise on
    127.0.0.1:port, register with the coordinator under test."""
    out = []
    for a in args:
        a = a.replace("$(POD_IP)", "127.0.0.1").replace("host.example", "127.0.0.1")
        a = re.sub(r"^0\.0\.0\.0:\d+$", f"127.0.0.1:{port}", a)
        a = re.sub(r"^(http://127\.0\.0\.1):\d+$", rf"\g<1>:{port}", a)
        a = re.sub(r"^http://(coordinator|pco-coordinator):\d+$", coordinator, a)
        out.append(a)
    return out


def stop(proc: subprocess.Popen, timeout: float) -> int | None:
    """SIGTERM, then the exit code (None: had to be killed)."""
    if proc.poll() is not None:
        return proc.returncode
    proc.send_signal(signal.SIGTERM)
    try:
        return proc.wait(timeout=timeout)
    except subprocess.TimeoutExpired:
        proc.kill()
        proc.wait()
        return None


@section("smoke: the manifests' commands on loopback")
def check_smoke(info: dict) -> None:
    d = binary_dir()
    if d is None:
        R.skip("smoke: coordinator and workers from the manifests' command lines", "no built worker and coordinator (set PCO_BIN_DIR or build target/release)")
        return
    if "cmd" not in info:
        R.fail("smoke: the Dockerfile CMD is known", "the Dockerfile checks did not yield it")
        return
    base_env = {k: v for k, v in os.environ.items() if not k.startswith("PCO_")}
    base_env.update(PATH=f"{d}{os.pathsep}{os.environ.get('PATH', '')}", RUST_LOG="warn")

    # Fail closed: empty tokens (the example files) and a non-loopback address: exit 2.
    with tempfile.TemporaryDirectory(prefix="pco-smoke-") as tmp:
        for binary, args, var in (
            ("coordinator", ["serve", "--listen", "0.0.0.0:0", "--db", str(Path(tmp) / "refused.db")], "PCO_TOKEN"),
            ("worker", ["serve", "--listen", "0.0.0.0:0"], "PCO_WORKER_TOKEN"),
        ):
            env = dict(base_env, PCO_TOKEN="", PCO_REGISTER_TOKEN="", PCO_WORKER_TOKEN="")
            p = subprocess.Popen([str(d / binary), *args], env=env, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
            try:
                _, err = p.communicate(timeout=20)
            except subprocess.TimeoutExpired:
                stop(p, 5)
                err = "(it started serving)"
            R.ok(f"smoke: {binary} with empty tokens refuses a non-loopback --listen (exit 2, names {var})", p.returncode == 2 and var in err, f"exit {p.returncode}: {err.strip()[:200]}")
        # The registration credential must differ from the API token, even on loopback.
        same = secrets.token_hex(16)
        env = dict(base_env, PCO_TOKEN=same, PCO_REGISTER_TOKEN=same, PCO_WORKER_TOKEN=secrets.token_hex(16))
        p = subprocess.Popen([str(d / "coordinator"), "serve", "--listen", "127.0.0.1:0", "--db", str(Path(tmp) / "same.db")], env=env, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
        try:
            _, err = p.communicate(timeout=20)
        except subprocess.TimeoutExpired:
            stop(p, 5)
            err = "(it started serving)"
        R.ok("smoke: coordinator with PCO_REGISTER_TOKEN = PCO_TOKEN refuses to start (exit 2, names PCO_REGISTER_TOKEN)", p.returncode == 2 and "PCO_REGISTER_TOKEN" in err, f"exit {p.returncode}: {err.strip()[:200]}")

    tokens = {k: secrets.token_hex(16) for k in SECRET_KEYS}
    # The coordinator gets all three (as every coordinator manifest gives it, checked above);
    # each worker exactly the tokens its manifest gives it (TOKEN_ENV).
    env = dict(base_env, **{k: tokens[k] for k in COORDINATOR_KEYS})
    procs: list[tuple[str, subprocess.Popen]] = []
    with tempfile.TemporaryDirectory(prefix="pco-smoke-") as tmp:
        try:
            cmd = info["cmd"]
            cargs = [a for a in cmd[1:]]
            cargs[cargs.index("--listen") + 1] = "127.0.0.1:0"
            cargs[cargs.index("--db") + 1] = str(Path(tmp) / "coordinator.db")
            coord = subprocess.Popen([str(d / cmd[0]), *cargs], env=env, stdout=subprocess.PIPE, stderr=subprocess.DEVNULL, text=True)
            procs.append(("coordinator", coord))
            line = wait_line(coord, "listening on http://", 60)
            if not R.ok("smoke: coordinator (Dockerfile CMD) prints `listening on http://ADDR`", line is not None):
                return
            curl = line.split()[-1]
            status, _ = http_get(f"{curl}/healthz")
            R.ok("smoke: coordinator /healthz answers 200 without a token", status == 200, str(status))
            status, _ = http_get(f"{curl}/v1/workers")
            R.ok("smoke: coordinator /v1/workers answers 401 without PCO_TOKEN", status == 401, str(status))

            # Registration takes PCO_REGISTER_TOKEN and no other; that token opens nothing else.
            probe_url = f"http://127.0.0.1:{free_port()}"
            reg = {"url": probe_url, "slots": 1}
            for label, tok in (("no token", None), ("PCO_TOKEN", tokens["PCO_TOKEN"]), ("PCO_WORKER_TOKEN", tokens["PCO_WORKER_TOKEN"])):
                status, _ = http_get(f"{curl}/v1/workers", tok, method="POST", body=reg)
                R.ok(f"smoke: coordinator refuses a registration with {label} (401)", status == 401, str(status))
            # Past the token, a registration stands or falls by its address and by the
            # worker's own answer to GET /v1/info (nothing listens at the probe URL).
            status, body = http_get(f"{curl}/v1/workers", tokens["PCO_REGISTER_TOKEN"], method="POST", body=reg)
            R.ok("smoke: coordinator takes PCO_REGISTER_TOKEN and refuses a URL that does not answer GET /v1/info (400 naming url)", status == 400 and json.loads(body or "{}").get("error", {}).get("message", "").startswith("url"), f"{status}: {body[:200]}")
            status, body = http_get(f"{curl}/v1/workers", tokens["PCO_REGISTER_TOKEN"], method="POST", body={"url": "http://169.254.169.254/latest", "slots": 1})
            R.ok("smoke: coordinator refuses to register a link-local address (400 naming url)", status == 400 and "never registered" in body, f"{status}: {body[:200]}")
            for path in ("/v1/workers", "/v1/jobs"):
                status, _ = http_get(f"{curl}{path}", tokens["PCO_REGISTER_TOKEN"])
                R.ok(f"smoke: coordinator GET {path} answers 401 with PCO_REGISTER_TOKEN (it grants nothing else)", status == 401, str(status))
            gone = f"{curl}/v1/workers/{urllib.parse.quote(probe_url, safe='')}"
            status, _ = http_get(gone, tokens["PCO_REGISTER_TOKEN"], method="DELETE")
            R.ok("smoke: coordinator DELETE /v1/workers/{url} answers 401 with PCO_REGISTER_TOKEN", status == 401, str(status))
            status, _ = http_get(gone, tokens["PCO_TOKEN"], method="DELETE")
            R.ok("smoke: coordinator DELETE /v1/workers/{url} with PCO_TOKEN answers 404 for the refused probe (never registered)", status == 404, str(status))

            want = {}
            for source, binary, args in COMMANDS:
                if binary != "worker" and not binary.endswith("/worker"):
                    continue
                port = free_port()
                wargs = localise(args, port, curl)
                keys = TOKEN_ENV.get(source)
                if not R.ok(f"smoke: {source}: the tokens its manifest gives the worker are known", keys is not None, "its static checks did not record them"):
                    keys = set(WORKER_KEYS)
                wenv = dict(base_env, **{k: tokens[k] for k in sorted(keys)})
                if source == "compose worker":
                    # The compose script itself, run by sh as the container would (HOSTNAME
                    # resolves to loopback here).
                    script = yaml.safe_load((DEPLOY / "docker-compose.yml").read_text())["services"]["worker"]["command"][-1]
                    script = script.replace("$$", "$")
                    script = re.sub(r"0\.0\.0\.0:\d+", f"127.0.0.1:{port}", script)
                    script = re.sub(r":\d+\"", f':{port}"', script)
                    script = re.sub(r"http://coordinator:\d+", curl, script)
                    argv = ["sh", "-ec", script]
                    wenv = dict(wenv, HOSTNAME="localhost")
                else:
                    argv = [str(d / "worker"), *wargs]
                w = subprocess.Popen(argv, env=wenv, stdout=subprocess.PIPE, stderr=subprocess.DEVNULL, text=True)
                procs.append((source, w))
                line = wait_line(w, "listening on http://", 30)
                R.ok(f"smoke: {source}: worker starts on loopback", line is not None, f"exit {w.poll()}")
                want[f"http://127.0.0.1:{port}"] = source
                status, _ = http_get(f"http://127.0.0.1:{port}/healthz")
                R.ok(f"smoke: {source}: worker /healthz answers 200 without a token", status == 200, str(status))
                status, _ = http_get(f"http://127.0.0.1:{port}/v1/info")
                R.ok(f"smoke: {source}: worker /v1/info answers 401 without PCO_WORKER_TOKEN", status == 401, str(status))
                if "PCO_WORKER_TOKEN" in keys:
                    mine = derived_bearer(tokens["PCO_WORKER_TOKEN"], f"http://127.0.0.1:{port}")
                    status, _ = http_get(f"http://127.0.0.1:{port}/v1/info", mine)
                    R.ok(f"smoke: {source}: worker /v1/info answers 200 to the bearer derived for its URL", status == 200, str(status))
                    theirs = derived_bearer(tokens["PCO_WORKER_TOKEN"], "http://169.254.169.254/latest")
                    status, _ = http_get(f"http://127.0.0.1:{port}/v1/info", theirs)
                    R.ok(f"smoke: {source}: worker /v1/info answers 401 to the bearer derived for another URL", status == 401, str(status))

            # Each registers itself (heartbeat every 5 s; the first at once).
            deadline, seen = time.monotonic() + 20, {}
            while time.monotonic() < deadline:
                status, body = http_get(f"{curl}/v1/workers", tokens["PCO_TOKEN"])
                if status == 200:
                    seen = {w["url"]: w for w in json.loads(body)}
                    if all(u in seen and seen[u].get("healthy") for u in want):
                        break
                time.sleep(0.3)
            for url, source in want.items():
                R.ok(f"smoke: {source}: registered with the coordinator as {url}, healthy", url in seen and seen[url].get("healthy") is True, str(seen.get(url)))
        finally:
            # SIGTERM, as every orchestrator here stops them: a clean exit 0.
            for source, p in reversed(procs):
                code = stop(p, 30)
                R.ok(f"smoke: {source}: SIGTERM stops it with exit 0", code == 0, f"exit {code}")


@section("README")
def check_readme() -> None:
    p = DEPLOY / "README.md"
    text = p.read_text(encoding="utf-8") if p.exists() else ""
    for needle in ("PCO_TOKEN", "PCO_REGISTER_TOKEN", "PCO_WORKER_TOKEN", "worker-tokens.env", "--insecure", "--scale worker=", "kubectl apply -k", "systemctl enable", "RUSTFLAGS", "only one coordinator"):
        R.ok(f"deploy/README.md mentions {needle}", needle.lower() in text.lower())


def main() -> int:
    check_yaml()
    docker = check_dockerfile() or {}
    check_compose()
    check_compose_config()
    info = check_k8s_base()
    check_k8s_overlay(info)
    check_systemd_units()
    check_systemd_analyze()
    check_flags()
    check_no_tokens()
    check_smoke(docker)
    check_readme()
    print(f"{R.passed} passed, {R.failed} failed, {R.skipped} skipped")
    return 1 if R.failed else 0


if __name__ == "__main__":
    sys.exit(main())
