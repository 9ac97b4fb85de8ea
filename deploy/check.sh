#!/usr/bin/env bash
# Offline checks of deploy/ (Dockerfile, docker-compose.yml, Kubernetes manifests, systemd
# units): see check_manifests.py for the list. Needs python3 with PyYAML (installed here if
# missing); uses kubectl or kustomize, systemd-analyze and the built binaries
# (target/release, or $PCO_BIN_DIR) when present, and reports each as skipped when not.
# The last line is `N passed, M failed, K skipped`; exits non-zero on any failure.
set -uo pipefail
here="$(cd "$(dirname "$0")" && pwd)"

if ! command -v python3 >/dev/null 2>&1; then
  echo "FAIL  python3 is not installed"
  echo "0 passed, 1 failed, 0 skipped"
  exit 1
fi
if ! python3 -c 'import yaml' 2>/dev/null; then
  echo "PyYAML missing: python3 -m pip install pyyaml"
  if ! python3 -m pip install --quiet pyyaml; then
    echo "FAIL  cannot install PyYAML"
    echo "0 passed, 1 failed, 0 skipped"
    exit 1
  fi
fi
exec python3 "$here/check_manifests.py" "$@"
