#!/usr/bin/env bash
# Python round trip of the study tables: installs pyarrow and pandas into a venv (kept in
# ~/.cache between runs), runs a small study with the given jamkit binary and checks every
# table with tests/python/check_tables.py. Any failure exits non-zero.
# Usage: .ci/python-tables.sh JAMKIT
set -euo pipefail
JAMKIT=$(realpath "$1")
ROOT=$(cd "$(dirname "$0")/.." && pwd)
VENV=${JAMKIT_CI_VENV:-$HOME/.cache/jamkit-ci-venv}
if ! "$VENV/bin/python" -c "import pyarrow, pandas" 2>/dev/null; then
  python3 -m venv "$VENV"
  "$VENV/bin/pip" install -q --disable-pip-version-check pyarrow pandas
fi
W=$(mktemp -d /tmp/jamkit-python.XXXXXX)
trap 'rm -rf "$W"' EXIT
cat > "$W/study.toml" <<'TOML'
name = "python check"
seed = 9
n = [16, 32]
pressure = [1e-2, 1e-4]
count = 2
changes = 2
response = true
to_strain = 0.002
steps = 4
TOML
"$JAMKIT" study "$W/study.toml" --out "$W/out" --quiet
"$VENV/bin/python" "$ROOT/tests/python/check_tables.py" "$W/out" "$JAMKIT"
