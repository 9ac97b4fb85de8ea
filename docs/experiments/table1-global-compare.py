#!/usr/bin/env python3
"""Table 1: the global search's delta beside Powell's and the best binary layout's.

    python3 docs/experiments/table1-global-compare.py GLOBAL.db [WALL_S]

Powell's deltas are read from docs/results/table1/README.md (the committed Powell report;
its re-run on the reduced cell gave every delta to the same printed digits, RESULTS.md).
The global run's come from its database: result.fun (the best point evaluated), the
screen's best layout (result_phases.screen.fun), and the winning polish. With WALL_S (the
campaign's wall time) it also prints evaluations per second.
"""
import json
import re
import sqlite3
import struct
import sys
from pathlib import Path

def fmt(v):
    """Three decimals, or three significant digits below 0.01 (the Hann-tapered deltas)."""
    return f"{v:.3f}" if abs(v) >= 0.01 else f"{v:.2e}"


root = Path(__file__).resolve().parents[2]
powell = {}
for line in (root / "docs/results/table1/README.md").read_text().splitlines():
    cells = [c.strip() for c in line.split("|")]
    if len(cells) > 10 and re.fullmatch(r"\d+", cells[1] or ""):
        # run | id | wave | N | Nb | Nc | Nd | band | paper δ | our δ | best seen | status | nfev
        powell[cells[2]] = (float(cells[10]), int(cells[13]), cells[9])

db = sqlite3.connect(sys.argv[1])
wall = float(sys.argv[2]) if len(sys.argv) > 2 else None
rows = db.execute(
    "SELECT j.name, j.status, j.result_fun, j.result_phases, j.result_nfev, "
    "(SELECT COUNT(*) FROM evaluations e WHERE e.job_id = j.id AND e.source = 'worker'), "
    "(SELECT COUNT(*) FROM evaluations e WHERE e.job_id = j.id) "
    "FROM jobs j ORDER BY j.rowid"
).fetchall()
print("| id | paper δ | Powell δ | best binary layout | global δ | global / Powell | winning polish: start, fun, nfev | global nfev (simulated) | Powell nfev |")
print("|---|---|---|---|---|---|---|---|---|")
better = same = worse = 0
no_worse_than_layout = 0
done = 0
for name, status, fun_bits, phases, nfev, simulated, total in rows:
    fun = struct.unpack("<d", fun_bits)[0] if fun_bits else float("nan")
    ph = json.loads(phases) if phases else {}
    screen = (ph.get("screen") or {}).get("fun")
    starts = ph.get("starts", [])
    won = min((s for s in starts if s.get("fun") is not None), key=lambda s: (s["fun"], s["start"]), default=None)
    if status != "succeeded":
        print(f"| {name} | {status} |")
        continue
    done += 1
    p, pn, paper = powell.get(name, (None, None, "—"))
    ratio = f"{fun / p:.2f}" if p else ""
    if p:
        # Powell's delta is printed to 3 digits: compare at that precision.
        if round(fun, 3) < p:
            better += 1
        elif round(fun, 3) == p:
            same += 1
        else:
            worse += 1
    if screen is not None and fun <= screen:
        no_worse_than_layout += 1
    polish = f"{won['start']}, {fmt(won['fun'])}, {won['nfev']}" if won else ""
    layout = fmt(screen) if screen is not None else "—"
    print(f"| {name} | {paper} | {p if p is not None else '—'} | {layout} | **{fmt(fun)}** | {ratio} | {polish} | {nfev} ({simulated}) | {pn if pn else '—'} |")
total_rows = sum(r[6] for r in rows)
simulated = db.execute("SELECT COUNT(*) FROM simulations").fetchone()[0]
print()
print(f"global better than Powell in {better}, equal in {same}, worse in {worse} of {better + same + worse}; "
      f"no worse than the best layout in {no_worse_than_layout} of {done} finished")
print(f"evaluations {total_rows}, simulations stored {simulated}")
if wall:
    print(f"wall {wall:.0f} s: {total_rows / wall:.1f} evaluations/s, {simulated / wall:.1f} simulations/s")
