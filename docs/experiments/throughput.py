#!/usr/bin/env python3
"""Sustained evaluations per second of one worker service: N default evaluations (the P
request of README "One evaluation", five stripes) posted by C concurrent clients.

    python3 docs/experiments/throughput.py http://127.0.0.1:8081 200 2 [P|S] [--ca CA.pem]
        [--keep-alive]

An `https` URL is verified against CA.pem (a worker's `--tls-cert`). By default every
request opens its own connection, so with TLS every evaluation pays a full handshake (the
worst case); with --keep-alive each client keeps one connection, as the coordinator's pool
does. Prints the wall time, evaluations per second and the median latency. Standard library
only; a measurement script, never part of the product.
"""
import argparse
import http.client
import json
import ssl
import statistics
import threading
import time
import urllib.parse
import urllib.request


def main() -> None:
    p = argparse.ArgumentParser()
    p.add_argument("url")
    p.add_argument("n", type=int)
    p.add_argument("clients", type=int)
    p.add_argument("wave", nargs="?", default="P")
    p.add_argument("--ca")
    p.add_argument("--keep-alive", action="store_true")
    args = p.parse_args()
    body = json.dumps({
        "experiment": {"wave": args.wave},
        "densities": [1.6, 0.4, 1.6, 0.4, 1.6, 0.4, 1.6, 0.4],
        "bands": [{"omega": [0, 2], "mu_over_pi": [0.2 * i, 0.2 * (i + 1)]} for i in range(5)],
    }).encode()
    context = ssl.create_default_context(cafile=args.ca) if args.ca else None
    target = urllib.parse.urlsplit(args.url)
    headers = {"Content-Type": "application/json"}

    def connect():
        if target.scheme == "https":
            return http.client.HTTPSConnection(target.hostname, target.port, context=context)
        return http.client.HTTPConnection(target.hostname, target.port)

    def once(conn):
        if conn is None:
            req = urllib.request.Request(args.url + "/v1/evaluate", data=body, headers=headers)
            urllib.request.urlopen(req, context=context).read()
            return
        conn.request("POST", "/v1/evaluate", body=body, headers=headers)
        r = conn.getresponse()
        r.read()
        assert r.status == 200, r.status

    # One warm-up evaluation: the worker prepares the column and plans the experiment once.
    once(None)
    latencies, lock, todo = [], threading.Lock(), iter(range(args.n))

    def client() -> None:
        conn = connect() if args.keep_alive else None
        while True:
            with lock:
                if next(todo, None) is None:
                    return
            t = time.perf_counter()
            once(conn)
            with lock:
                latencies.append(time.perf_counter() - t)

    start = time.perf_counter()
    threads = [threading.Thread(target=client) for _ in range(args.clients)]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    wall = time.perf_counter() - start
    mode = "keep-alive" if args.keep_alive else "a connection per request"
    print(f"{args.n} evaluations, {args.clients} clients ({mode}): {wall:.2f} s, "
          f"{args.n / wall:.1f} evaluations/s, "
          f"median latency {statistics.median(latencies) * 1e3:.1f} ms")


if __name__ == "__main__":
    main()
