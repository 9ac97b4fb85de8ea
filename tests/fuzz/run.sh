#!/usr/bin/env bash
# Fuzzes both services from their own OpenAPI documents (schemathesis from PyPI): every
# check (tests/fuzz/fuzz.py says where 400 and 413 are expected of schema-valid input), a
# bounded number of examples, then looks for rows the invalid requests left behind.
#   bash tests/fuzz/run.sh [--max-examples N]
# Installs schemathesis into the CI venv (${PCO_CI_VENV:-$HOME/.cache/pco-ci-venv}) and
# builds the release binaries if needed; exits non-zero on any failure.
set -euo pipefail
here="$(cd "$(dirname "${BASH_SOURCE[0]}")" && pwd)"
root="$(cd "$here/../.." && pwd)"

venv="${PCO_CI_VENV:-$HOME/.cache/pco-ci-venv}"
if [[ ! -x "$venv/bin/python" ]]; then
    python3 -m venv "$venv"
fi
if ! "$venv/bin/python" -c 'import schemathesis' 2>/dev/null; then
    "$venv/bin/python" -m pip install --quiet --disable-pip-version-check 'schemathesis>=4,<5'
fi

if [[ -z "${PCO_BIN_DIR:-}" ]]; then
    (cd "$root" && cargo build --release --quiet -p coordinator -p worker)
fi
export PCO_BIN_DIR="${PCO_BIN_DIR:-$root/target/release}"
export PATH="$venv/bin:$PATH"
exec "$venv/bin/python" "$here/fuzz.py" "$@"
