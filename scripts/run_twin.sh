#!/usr/bin/env bash
# The main job: set up if needed, then run the hardware twin at its small default
# (shipped checkpoints; about 3 minutes on 2 cores).
# Extra arguments go to the experiment, e.g. `./scripts/run_twin.sh --seed 3`.
set -euo pipefail
ROOT="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
bash "$ROOT/scripts/bootstrap.sh"
cd "$ROOT"
exec "$ROOT/.venv/bin/python" -m experiments.hardware_twin "$@"
