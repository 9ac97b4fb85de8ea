#!/usr/bin/env bash
# The global search's screen on one one-slot worker against two (issue 14's target: two
# workers take <= 0.55x the serial wall time). The default P column, Nc = 8: 256 layouts,
# one polish of one evaluation (so the job is the screen). The screen's wall time is read
# from the database: the last screen row's commit time minus the first's (the baseline, and
# with it the worker's cold start, comes before the screen and is not counted).
#
#   bash docs/experiments/screen-speedup.sh [RUNS]     # default 3 runs of each
set -euo pipefail
cd "$(dirname "$0")/../.."
runs="${1:-3}"
out=$(mktemp -d)
cargo build --release -p coordinator >/dev/null
cat >"$out/job.json" <<'JSON'
{"name": "screen-speedup", "band": {"omega": [0, 2], "mu_over_pi": [0.6, 0.8]},
 "optimizer": {"method": "global", "polish": 1, "maxfev": 1}}
JSON
for workers in 1 2; do
  for r in $(seq "$runs"); do
    db="$out/w$workers-r$r.db"
    ./target/release/coordinator run "$out/job.json" --local-workers "$workers" --slots 1 \
      --db "$db" --report "$out/report-$workers-$r" --quiet >/dev/null
    python3 - "$db" "$workers" <<'PY'
import sqlite3, sys
from datetime import datetime
db, workers = sys.argv[1], sys.argv[2]
t = lambda s: datetime.fromisoformat(s.replace("Z", "+00:00")).timestamp()
c = sqlite3.connect(db)
rows = c.execute("SELECT created_at, source, elapsed_s FROM evaluations WHERE phase = 'screen' ORDER BY seq").fetchall()
first = min(t(r[0]) for r in rows)
last = max(t(r[0]) for r in rows)
worker = sum(1 for r in rows if r[1] == "worker")
elapsed = sorted(r[2] for r in rows if r[1] == "worker")
print(f"workers={workers} layouts={len(rows)} simulated={worker} screen_span_s={last - first:.3f} "
      f"median_worker_elapsed_ms={1e3 * elapsed[len(elapsed) // 2]:.1f}")
PY
  done
done
rm -rf "$out"
