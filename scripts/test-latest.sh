#!/usr/bin/env bash
# The whole suite against the newest release of every dependency, ignoring uv.lock, in its own
# environment (.venv-latest, its own numba cache): a moved dependency is found here, on
# purpose, not by a new user. Prints the packages that differ from the lock first. When it
# passes, scripts/lock.sh takes the new versions. Extra arguments go to pytest.
set -euo pipefail
cd "$(dirname "$0")/.."
bash scripts/setup.sh  # .uv/ and the browser, as for the locked suite
export UV_PYTHON_DOWNLOADS=never
PY=${PYTHON:-python3}
rm -rf .venv-latest
.uv/bin/uv venv --quiet --python "$PY" .venv-latest
.uv/bin/uv pip install --quiet --python .venv-latest/bin/python --upgrade -e ".[test,grippers]"
echo "newest releases that differ from uv.lock:"
.uv/bin/uv export --quiet --frozen --extra test --extra grippers --no-hashes --no-emit-project \
    | grep -E '^[A-Za-z0-9_.-]+==' | sed 's/ .*//' | sort -f >.venv-latest/locked.txt
.uv/bin/uv pip freeze --python .venv-latest/bin/python --exclude-editable | sort -f \
    >.venv-latest/latest.txt
diff .venv-latest/locked.txt .venv-latest/latest.txt | sed -n 's/^> /  /p' || true
export NUMBA_CACHE_DIR="$PWD/.venv-latest/numba-cache"
.venv-latest/bin/ruff check src tests benchmarks
.venv-latest/bin/ruff format --check src tests benchmarks
exec .venv-latest/bin/python -m pytest "$@"
