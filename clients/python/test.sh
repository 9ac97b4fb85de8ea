#!/usr/bin/env bash
# The Python client's tests: installs pco-client (with pandas and matplotlib, for
# evaluations_frame and the README's plotting example) and pytest into a venv, then runs
# the tests from the repository root against real services started from the release
# binaries (target/release/, or $PCO_BIN_DIR; build them first:
# cargo build --release -p coordinator -p worker). Exits non-zero when a test fails.
set -euo pipefail
root="$(cd "$(dirname "$0")/../.." && pwd)"
cd "$root"

venv="${PCO_CI_VENV:-$HOME/.cache/pco-ci-venv}"
if [ ! -x "$venv/bin/python3" ]; then
  python3 -m venv "$venv"
fi
py="$venv/bin/python3"
# setuptools builds in the source tree; a stale build/ could carry deleted modules along.
rm -rf clients/python/build clients/python/pco_client.egg-info
# The package is installed, not imported from the source tree, so the tests see what a
# user's pip install gives; --force-reinstall --no-deps rebuilds it even when the version
# number did not change.
"$py" -m pip install --quiet --disable-pip-version-check "./clients/python[plot]" pytest
"$py" -m pip install --quiet --disable-pip-version-check --no-deps --force-reinstall ./clients/python
exec "$py" -m pytest -q clients/python/tests "$@"
