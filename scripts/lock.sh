#!/usr/bin/env bash
# Refresh uv.lock to the newest versions pyproject.toml allows (or, with arguments, move only
# those: scripts/lock.sh mujoco numba), then install them. Run the suite before committing the
# new lock: bash scripts/test.sh. When: after scripts/test-latest.sh passes, or to take a fix.
# uv itself moves by hand: write the new version into the command below,
#   .uv/bin/uv pip compile --generate-hashes - <<<"uv==X.Y.Z" >scripts/uv-requirements.txt
set -euo pipefail
cd "$(dirname "$0")/.."
bash scripts/setup.sh --uv-only
export UV_PYTHON_DOWNLOADS=never
if [ $# -eq 0 ]; then
    .uv/bin/uv lock --upgrade --python "${PYTHON:-python3}"
else
    .uv/bin/uv lock $(printf -- '--upgrade-package %s ' "$@") --python "${PYTHON:-python3}"
fi
.uv/bin/uv sync --quiet --locked --extra test --extra grippers --python "${PYTHON:-python3}"
echo "uv.lock refreshed; now: bash scripts/test.sh, then commit uv.lock" >&2
