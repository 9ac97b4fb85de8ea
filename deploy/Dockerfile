# syntax=docker/dockerfile:1
#
# One image with both binaries: `coordinator` (the default command) and `worker`.
# Build from the repository root (the context must hold Cargo.toml and .cargo/):
#
#   docker build -f deploy/Dockerfile -t pco-optimizer .
#
# CPU baseline. The repository's .cargo/config.toml builds for x86-64-v3 (AVX2: Intel Haswell,
# AMD Excavator/Zen, 2013 and later); such a binary dies with SIGILL ("illegal instruction")
# on an older CPU. For those, override the flags (results are bit-identical either way: the
# kernel uses no fused multiply-add):
#
#   docker build -f deploy/Dockerfile --build-arg RUSTFLAGS="-C target-cpu=x86-64" -t pco-optimizer .
#
# RUSTFLAGS replaces the config's flags entirely, so an empty value would also drop
# x86-64-v3: the build below unsets it unless it was given a value.
#
# Runtime: non-root (uid/gid 10001), /data is the volume for the coordinator's SQLite file,
# 8080 is the coordinator's port and 8081 the worker's by convention (both are flags).
# The HEALTHCHECK probes http://127.0.0.1:$PCO_HEALTH_PORT/healthz (default 8080, the
# coordinator); a worker container sets PCO_HEALTH_PORT=8081. Neither binary has a health
# subcommand, so the image carries curl for it. Kubernetes ignores HEALTHCHECK and uses the
# probes in deploy/k8s/.

FROM rust:1-bookworm AS builder
WORKDIR /src
COPY . .
ARG RUSTFLAGS
RUN --mount=type=cache,target=/usr/local/cargo/registry,sharing=locked \
    --mount=type=cache,target=/usr/local/cargo/git,sharing=locked \
    --mount=type=cache,target=/src/target,sharing=locked \
    set -eu; \
    if [ -z "${RUSTFLAGS:-}" ]; then unset RUSTFLAGS; fi; \
    cargo build --release --locked -p worker -p coordinator; \
    mkdir -p /out; \
    cp target/release/worker target/release/coordinator /out/; \
    strip --strip-debug /out/worker /out/coordinator; \
    /out/worker --version; /out/coordinator --version

FROM debian:bookworm-slim
RUN set -eu; \
    apt-get update; \
    apt-get install -y --no-install-recommends ca-certificates curl; \
    rm -rf /var/lib/apt/lists/*; \
    groupadd --system --gid 10001 pco; \
    useradd --system --uid 10001 --gid 10001 --home-dir /data --no-create-home \
        --shell /usr/sbin/nologin pco; \
    mkdir -p /data; \
    chown 10001:10001 /data; \
    chmod 0750 /data
COPY --from=builder /out/worker /out/coordinator /usr/local/bin/
ENV RUST_LOG=info \
    PCO_HEALTH_PORT=8080
USER 10001:10001
WORKDIR /data
VOLUME ["/data"]
EXPOSE 8080 8081
STOPSIGNAL SIGTERM
HEALTHCHECK --interval=10s --timeout=3s --start-period=30s --retries=3 \
    CMD curl -fsS -o /dev/null "http://127.0.0.1:${PCO_HEALTH_PORT}/healthz" || exit 1
# Listening beyond loopback needs PCO_TOKEN (or --insecure): without it the coordinator
# refuses to start, by design. Workers register with PCO_REGISTER_TOKEN (set it on the
# coordinator too, different from PCO_TOKEN) and never get PCO_TOKEN; a worker container
# (`worker serve ...` as the command) needs PCO_WORKER_TOKEN beyond loopback.
CMD ["coordinator", "serve", "--listen", "0.0.0.0:8080", "--db", "/data/coordinator.db"]
