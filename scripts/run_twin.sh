#!/usr/bin/env bash
# The main job: set up if needed, then run the flagship demo at its small default.
# Extra arguments go to the experiment, e.g. `./scripts/run_twin.sh --seed 3`.
set -euo pipefail
ROOT="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
bash "$ROOT/scripts/bootstrap.sh"
cd "$ROOT"
exec "$ROOT/.venv/bin/python" -m experiments.crowd_demo "$@"
