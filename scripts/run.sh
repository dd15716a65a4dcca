#!/usr/bin/env bash
# Set up, then run springmesh's main job. Extra arguments go to the command.
set -euo pipefail
cd "$(dirname "$0")/.."
bash scripts/setup.sh
if [ $# -eq 0 ]; then set -- reproduce; fi
exec .venv/bin/springmesh "$@"
