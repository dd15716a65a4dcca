#!/usr/bin/env bash
# Create .venv and install into it exactly the versions in uv.lock (springmesh editable, with
# its test tools). uv itself is pinned by scripts/uv-requirements.txt (with hashes) and lives
# in .uv/. uv.lock pins every package with its hashes; pyproject.toml keeps the ranges a
# library user needs. scripts/lock.sh refreshes the lock; scripts/test-latest.sh tries the
# newest releases without it. With --uv-only it only brings .uv/ (scripts/lock.sh).
set -euo pipefail
cd "$(dirname "$0")/.."
PY=${PYTHON:-python3}
if ! "$PY" -c 'import sys; assert sys.version_info >= (3, 11)' 2>/dev/null; then
    echo "springmesh needs Python >= 3.11 (found: $("$PY" --version 2>&1))" >&2
    exit 1
fi
want_uv=$(sed -n 's/^uv==\([0-9.]*\).*/\1/p' scripts/uv-requirements.txt)
if [ "$(.uv/bin/uv --version 2>/dev/null | cut -d' ' -f2)" != "$want_uv" ]; then
    rm -rf .uv
    if ! "$PY" -m venv .uv 2>/dev/null; then
        # Debian ships venv separately.
        if [ "$(id -u)" = 0 ] && command -v apt-get >/dev/null; then
            apt-get update -qq && apt-get install -y -qq python3-venv >/dev/null
            rm -rf .uv && "$PY" -m venv .uv
        else
            echo "python3 -m venv failed: install python3-venv (sudo apt-get install python3-venv)" >&2
            exit 1
        fi
    fi
    .uv/bin/python -m pip install -q --disable-pip-version-check --require-hashes \
        -r scripts/uv-requirements.txt
fi
if [ "${1:-}" = --uv-only ]; then exit 0; fi
# Never download a Python of uv's own: use the one found above. --locked: refuse a lock that
# no longer matches pyproject.toml (run scripts/lock.sh).
export UV_PYTHON_DOWNLOADS=never
.uv/bin/uv sync --quiet --locked --extra test --extra grippers --python "$PY"
bash scripts/setup_browser.sh
