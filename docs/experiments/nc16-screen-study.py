#!/usr/bin/env python3
"""How good is the seeded screen on Nc = 16? Against every layout, and against random picks.

    python3 docs/experiments/nc16-screen-study.py NC16-EXHAUSTIVE.db TABLE1-GLOBAL.db

For each (wave, band): the best of all 65,536 binary layouts (nc16-exhaustive.toml), the
seeded screen's best within 4096 (table1-global.toml) and its rank among all layouts, and
the best of 4096 layouts drawn at random without replacement (median and 10th/90th
percentile over 200 draws, from the exhaustive values; seeded, so reproducible).
"""
import random
import sqlite3
import struct
import sys


def screens(path, suffix):
    db = sqlite3.connect(path)
    out = {}
    for jid, name in db.execute("SELECT id, name FROM jobs"):
        if not name.endswith(suffix) or "Nc16" not in name:
            continue
        key = name[: len(name) - len(suffix)] if suffix else name
        vals = {}
        for x, v in db.execute(
            "SELECT x, value_bits FROM evaluations WHERE job_id = ? AND phase = 'screen'", (jid,)
        ):
            vals[x] = struct.unpack("<d", v)[0]
        out[key] = vals
    return out


every = screens(sys.argv[1], "-all")
seeded = screens(sys.argv[2], "")
rng = random.Random(0)
print("| search | layouts | best of all | seeded best (4096) | its rank | random 4096: median best (p10-p90) | seeded / random median |")
print("|---|---|---|---|---|---|---|")
for key in sorted(every):
    allv = sorted(v for v in every[key].values() if v == v)
    s = seeded.get(key, {})
    sb = min((v for v in s.values() if v == v), default=float("nan"))
    rank = sum(1 for v in allv if v < sb) + 1
    values = list(every[key].values())
    draws = sorted(min(rng.sample(values, 4096)) for _ in range(200))
    med, p10, p90 = draws[100], draws[20], draws[180]
    print(f"| {key} | {len(values)} | {allv[0]:.4f} | {sb:.4f} | {rank} | {med:.4f} ({p10:.4f}-{p90:.4f}) | {sb / med:.3f} |")
