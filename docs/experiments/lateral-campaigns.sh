#!/usr/bin/env bash
# Runs the fig2, fig3 and fig6 campaigns on both lateral cells and compares every stored
# fixed evaluation: band energies and group velocity, reduced against full, as relative
# differences (issue 13). Also writes the reduced run's report beside each database.
#
#   bash docs/experiments/lateral-campaigns.sh [OUT_DIR]    # default /tmp/lateral-campaigns
#   CAMPAIGNS=fig6-meander bash docs/experiments/lateral-campaigns.sh   # one of them
set -euo pipefail
cd "$(dirname "$0")/../.."
out="${1:-/tmp/lateral-campaigns}"
mkdir -p "$out"
cargo build --release -p coordinator >/dev/null
for c in ${CAMPAIGNS:-fig2-wave-speed fig3-homogeneous fig6-meander}; do
  for lateral in reduced full; do
    # The campaign's shared [experiment] table takes the cell; entries inherit it.
    sed "s/^\[experiment\]$/[experiment]\nlateral = \"$lateral\"/" "examples/$c.toml" >"$out/$c-$lateral.toml"
    grep -q "lateral = \"$lateral\"" "$out/$c-$lateral.toml"
    start=$(date +%s.%N)
    ./target/release/coordinator run "$out/$c-$lateral.toml" --local-workers 2 \
      --db "$out/$c-$lateral.db" --report "$out/$c-$lateral-report" --quiet >/dev/null
    echo "$c $lateral: $(echo "$(date +%s.%N) - $start" | bc) s"
  done
  python3 - "$out/$c-reduced.db" "$out/$c-full.db" "$c" <<'PY'
import json, sqlite3, sys
def load(path):
    rows = sqlite3.connect(path).execute(
        "SELECT entry, response FROM fixed_evaluations WHERE status = 'done'").fetchall()
    return {e: json.loads(r) for e, r in rows}
reduced, full = load(sys.argv[1]), load(sys.argv[2])
assert reduced.keys() == full.keys() and reduced, (reduced.keys(), full.keys())
band = gv = 0.0
for e in sorted(reduced):
    r, f = reduced[e], full[e]
    band = max(band, max(abs(a / b - 1) for a, b in zip(r["band_energy"], f["band_energy"])))
    if r["group_velocity"] and f["group_velocity"]:
        gv = max(gv, abs(r["group_velocity"] / f["group_velocity"] - 1))
    print(f"  {e}: simulated {r['simulated_particles']} / {f['simulated_particles']} of {f['particles']}")
print(f"{sys.argv[3]}: {len(reduced)} fixed evaluations; band energies differ by at most "
      f"{band:.2e} relative, group velocities by {gv:.2e}")
PY
done
