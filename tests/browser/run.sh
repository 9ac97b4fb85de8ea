#!/usr/bin/env bash
# The dashboard's browser test: headless Chromium (Debian's `chromium` and
# `chromium-driver`) driven by Selenium against the real release binaries; first, when
# node is installed, the page's pure functions (lib.js) under `node --test`.
#   bash tests/browser/run.sh [pytest args...]
# Installs selenium and pytest into the CI venv (${PCO_CI_VENV:-$HOME/.cache/pco-ci-venv}),
# builds the release binaries if needed, and exits non-zero on any failure. Skips (exit 0,
# with a message) only when chromium or chromedriver is not installed.
set -euo pipefail
here="$(cd "$(dirname "${BASH_SOURCE[0]}")" && pwd)"
root="$(cd "$here/../.." && pwd)"

if command -v node >/dev/null; then
    node --test "$here/lib.test.mjs"
else
    echo "tests/browser: lib.test.mjs SKIPPED: node not installed (the Selenium suite still" \
         "calls lib.js in the page)"
fi

chromium="${CHROMIUM:-$(command -v chromium || command -v chromium-browser || true)}"
driver="${CHROMEDRIVER:-$(command -v chromedriver || true)}"
if [[ -z "$chromium" || -z "$driver" ]]; then
    echo "tests/browser: SKIPPED: chromium or chromedriver not installed" \
         "(apt-get install -y chromium chromium-driver)"
    exit 0
fi
export CHROMIUM="$chromium" CHROMEDRIVER="$driver"

venv="${PCO_CI_VENV:-$HOME/.cache/pco-ci-venv}"
if [[ ! -x "$venv/bin/python" ]]; then
    python3 -m venv "$venv"
fi
"$venv/bin/python" -m pip install --quiet --disable-pip-version-check selenium pytest

if [[ -z "${PCO_BIN_DIR:-}" ]]; then
    (cd "$root" && cargo build --release --quiet -p coordinator -p worker)
fi

cd "$here"
exec "$venv/bin/python" -m pytest -p no:cacheprovider -v "$@" test_dashboard.py
