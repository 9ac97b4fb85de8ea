#!/bin/bash
# Interleaved wall-time comparison of worker binaries (BENCHMARKS.md, session 3).
# usage: interleave.sh ROUNDS THREADS BINARY...
# Each round runs `BINARY bench --threads THREADS --repetitions 3 --json` once per binary, in
# turn, so slow spells of the host hit every binary alike; prints per binary the median and
# the minimum of the rounds' us per step, then every round.
set -euo pipefail
rounds=$1; threads=$2; shift 2
for _ in $(seq "$rounds"); do
  for b in "$@"; do
    "$b" bench --threads "$threads" --repetitions 3 --json 2>/dev/null |
      python3 -c "import json,sys; print('$b', json.load(sys.stdin)['step_wall_s'] * 1e6)"
  done
done | python3 -c '
import sys, statistics as st
d = {}
for line in sys.stdin:
    b, v = line.split()
    d.setdefault(b, []).append(float(v))
for b, v in d.items():
    print(b, "median %.1f min %.1f n %d:" % (st.median(v), min(v), len(v)), " ".join("%.0f" % x for x in v))'
