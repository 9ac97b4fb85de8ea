#!/usr/bin/env python3
"""Sustained evaluations per second of one worker service: N default evaluations (the P
request of README "One evaluation", five stripes) posted by C concurrent clients.

    python3 docs/experiments/throughput.py http://127.0.0.1:8081 200 2 [P|S] [CA.pem]

An `https` URL is verified against CA.pem (a worker's `--tls-cert`). Every request opens its
own connection (urllib), so with TLS every evaluation pays a full handshake: the worst case
(the coordinator's pool keeps its connections).

Prints the wall time, evaluations per second and the median latency. Standard library only;
a measurement script, never part of the product.
"""
import json
import ssl
import statistics
import sys
import threading
import time
import urllib.request


def main() -> None:
    url, n, clients = sys.argv[1], int(sys.argv[2]), int(sys.argv[3])
    wave = sys.argv[4] if len(sys.argv) > 4 else "P"
    context = ssl.create_default_context(cafile=sys.argv[5]) if len(sys.argv) > 5 else None
    body = json.dumps({
        "experiment": {"wave": wave},
        "densities": [1.6, 0.4, 1.6, 0.4, 1.6, 0.4, 1.6, 0.4],
        "bands": [{"omega": [0, 2], "mu_over_pi": [0.2 * i, 0.2 * (i + 1)]} for i in range(5)],
    }).encode()
    request = lambda: urllib.request.Request(
        url + "/v1/evaluate", data=body, headers={"Content-Type": "application/json"})
    # One warm-up evaluation: the worker prepares the column and plans the experiment once.
    urllib.request.urlopen(request(), context=context).read()
    latencies, lock, todo = [], threading.Lock(), iter(range(n))

    def client() -> None:
        while True:
            with lock:
                if next(todo, None) is None:
                    return
            t = time.perf_counter()
            urllib.request.urlopen(request(), context=context).read()
            with lock:
                latencies.append(time.perf_counter() - t)

    start = time.perf_counter()
    threads = [threading.Thread(target=client) for _ in range(clients)]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    wall = time.perf_counter() - start
    print(f"{n} evaluations, {clients} clients: {wall:.2f} s, {n / wall:.1f} evaluations/s, "
          f"median latency {statistics.median(latencies) * 1e3:.1f} ms")


if __name__ == "__main__":
    main()
