#!/usr/bin/env bash
# Creates ./.venv (Python 3.11) and installs the project: `bootstrap.sh` what serving
# needs, `bootstrap.sh test` with the test extra as well.
# The stamp .venv/.hipstress-installed records what was installed; it re-installs only
# when pyproject.toml changed since then or when the test extra is wanted and missing
# (an install with the test extra also serves).
set -euo pipefail
cd "$(dirname "$0")/.."
want=${1:-serve}
case "$want" in
    serve | test) ;;
    *) echo "usage: $0 [serve|test]" >&2; exit 2 ;;
esac
PY=${PYTHON:-python3.11}
command -v "$PY" >/dev/null 2>&1 || PY=python3
if [ ! -x .venv/bin/python ]; then
    "$PY" -m venv .venv
fi
stamp=.venv/.hipstress-installed
have=$(cat "$stamp" 2>/dev/null || true)
if [ ! -f "$stamp" ] || [ pyproject.toml -nt "$stamp" ] \
        || { [ "$want" = test ] && [ "$have" != test ]; }; then
    # A venv that has the test extra keeps it complete when pyproject.toml changes.
    [ "$have" = test ] && want=test
    spec=.
    [ "$want" = test ] && spec=".[test]"
    .venv/bin/python -m pip install --quiet --upgrade pip
    .venv/bin/python -m pip install --quiet -e "$spec"
    echo "$want" > "$stamp"
fi
