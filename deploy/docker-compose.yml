# One coordinator and N self-registering workers on one Docker host.
#
#   cd deploy
#   # the tokens (README.md, "Tokens"): the coordinator's three, the workers' two
#   printf 'PCO_TOKEN=%s\nPCO_REGISTER_TOKEN=%s\nPCO_WORKER_TOKEN=%s\n' "$(openssl rand -hex 32)" "$(openssl rand -hex 32)" "$(openssl rand -hex 32)" > tokens.env
#   grep -v '^PCO_TOKEN=' tokens.env > worker-tokens.env
#   docker compose up --build -d --scale worker=8
#   curl -H "Authorization: Bearer $PCO_TOKEN" http://127.0.0.1:8080/v1/workers
#
# The coordinator's SQLite file lives in the named volume `coordinator-data` (survives
# `docker compose down`; `down -v` deletes it). Workers have no fixed name, hostname or host
# port, so `--scale worker=N` works; each replica registers its own address (below).
# Workers on other machines: README.md, "Docker Compose".

name: pco

x-pco-build: &pco-build
  context: ..
  dockerfile: deploy/Dockerfile
  # Older CPUs than x86-64-v3 (Haswell, 2013): uncomment (README.md, "Image").
  # args:
  #   RUSTFLAGS: "-C target-cpu=x86-64"

services:
  coordinator:
    build: *pco-build
    image: pco-optimizer:latest
    command:
      - coordinator
      - serve
      - --listen
      - 0.0.0.0:8080
      - --db
      - /data/coordinator.db
    # Registered workers must answer GET /v1/info and lie in --register-allow (default
    # loopback and the private ranges: the compose network's 172.16/12 or 192.168/16).
    # tokens.env: PCO_TOKEN guards the API (users only), PCO_REGISTER_TOKEN worker
    # registration (and nothing else), PCO_WORKER_TOKEN is the key of the bearer the
    # coordinator derives for each worker URL (never sent itself). A
    # non-loopback --listen without PCO_TOKEN refuses to start; without PCO_REGISTER_TOKEN
    # registration is closed (401).
    env_file:
      - tokens.env
    environment:
      RUST_LOG: info
    volumes:
      - coordinator-data:/data
    tmpfs:
      - /tmp
    read_only: true
    ports:
      # Loopback of the Docker host by default. Workers on other machines need it reachable:
      # COORDINATOR_PUBLISH=0.0.0.0:8080 docker compose up ...
      - "${COORDINATOR_PUBLISH:-127.0.0.1:8080}:8080"
    healthcheck:
      test: ["CMD", "curl", "-fsS", "-o", "/dev/null", "http://127.0.0.1:8080/healthz"]
      interval: 10s
      timeout: 3s
      start_period: 30s
      retries: 3
    # SIGTERM stops the searches (they resume at the next start from stored evaluations).
    stop_signal: SIGTERM
    stop_grace_period: 30s
    restart: unless-stopped

  worker:
    build: *pco-build
    image: pco-optimizer:latest
    # Each replica advertises its own container address, found at start. The IPv4 address
    # of its hostname is used rather than the hostname itself: Docker's DNS resolves a
    # container's hostname (its short id) but not every engine does (Podman), and an
    # address needs no DNS at all. A restarted replica re-registers under its new address;
    # the old one leaves the pool after --worker-expiry without heartbeat.
    # `$$` is a literal `$` for the shell (compose would interpolate a single one).
    command:
      - sh
      - -ec
      - |
        set -- $$(getent ahostsv4 "$${HOSTNAME:-$$(cat /etc/hostname)}")
        exec worker serve \
          --listen 0.0.0.0:8081 \
          --slots 1 \
          --coordinator http://coordinator:8080 \
          --advertise-url "http://$${1:?cannot resolve this container's address}:8081"
    # worker-tokens.env (tokens.env without PCO_TOKEN: a worker never holds the user
    # token): PCO_WORKER_TOKEN guards this worker's /v1/*, opened by the bearer derived from
    # it for the --advertise-url above; PCO_REGISTER_TOKEN is sent when registering. A
    # worker the coordinator names itself (`--worker http://worker-1:8081`, no
    # registration) needs `--public-url http://worker-1:8081`, the same URL.
    env_file:
      - worker-tokens.env
    environment:
      RUST_LOG: info
      PCO_HEALTH_PORT: "8081"
    # One CPU per replica and one slot each: `--scale worker=N` uses N cores. The worker
    # sizes its thread pool from the CPU quota (all cores / slots).
    deploy:
      resources:
        limits:
          cpus: "1"
          memory: 2g
    # No `ports`: the coordinator reaches workers on the compose network.
    expose:
      - "8081"
    # A tmpfs on /data keeps each replica from getting an anonymous volume (the image
    # declares VOLUME /data for the coordinator); a worker writes no file.
    tmpfs:
      - /tmp
      - /data
    read_only: true
    healthcheck:
      test: ["CMD", "curl", "-fsS", "-o", "/dev/null", "http://127.0.0.1:8081/healthz"]
      interval: 10s
      timeout: 3s
      start_period: 10s
      retries: 3
    depends_on:
      coordinator:
        condition: service_healthy
    # SIGTERM: the worker stops taking requests and finishes in-flight evaluations for up
    # to 60 s (--shutdown-timeout-s); Docker's default 10 s would cut them short.
    stop_signal: SIGTERM
    stop_grace_period: 75s
    restart: unless-stopped

volumes:
  coordinator-data:
