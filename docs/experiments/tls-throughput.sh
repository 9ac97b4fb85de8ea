#!/usr/bin/env bash
# What TLS costs a worker's throughput at the default column: ROUNDS rounds, each serving
# one worker over plain HTTP and then the same worker over TLS (a certificate made here by
# openssl), N default P evaluations from 2 clients each time, with a connection kept per
# client (as the coordinator's pool does) and with a new connection, so a full handshake,
# per evaluation (throughput.py).
#   bash docs/experiments/tls-throughput.sh [ROUNDS] [N]
# Prints one line per measurement; BENCHMARKS.md quotes the medians.
set -euo pipefail
rounds="${1:-5}"
n="${2:-300}"
root="$(cd "$(dirname "${BASH_SOURCE[0]}")/../.." && pwd)"
bin="${PCO_BIN_DIR:-$root/target/release}"
tmp="$(mktemp -d)"
trap 'kill $(jobs -p) 2>/dev/null || true; rm -rf "$tmp"' EXIT
openssl req -x509 -newkey ec -pkeyopt ec_paramgen_curve:prime256v1 -nodes -days 2 \
    -keyout "$tmp/key.pem" -out "$tmp/cert.pem" -subj /CN=localhost \
    -addext "subjectAltName=DNS:localhost,IP:127.0.0.1" \
    -addext "basicConstraints=critical,CA:FALSE" 2>/dev/null

measure() { # scheme extra-args...
    local scheme="$1"; shift
    "$bin/worker" serve --listen 127.0.0.1:0 --slots 2 --threads-per-slot 1 "$@" \
        > "$tmp/out" 2> "$tmp/err" &
    local pid=$!
    local url=""
    for _ in $(seq 100); do
        url="$(sed -n 's/^listening on //p' "$tmp/out")"
        [[ -n "$url" ]] && break
        sleep 0.1
    done
    echo -n "$scheme: "
    python3 "$root/docs/experiments/throughput.py" "$url" "$n" 2 P --ca "$tmp/cert.pem" --keep-alive
    echo -n "$scheme: "
    python3 "$root/docs/experiments/throughput.py" "$url" "$n" 2 P --ca "$tmp/cert.pem"
    kill "$pid"; wait "$pid" 2>/dev/null || true
}

for _ in $(seq "$rounds"); do
    measure http
    measure https --tls-cert "$tmp/cert.pem" --tls-key "$tmp/key.pem"
done
