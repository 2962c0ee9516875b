#!/usr/bin/env bash
# Set up sncbf_mj on a fresh Debian/Ubuntu machine, idempotently:
#   1. the EGL system libraries for offscreen rendering (apt-get, needs root);
#   2. a virtual environment in .venv with torch==2.13.0 (CPU) and pinned packages.
# Re-running is cheap: each step is skipped when already done.
set -euo pipefail
ROOT="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
VENV="$ROOT/.venv"
PY="${PYTHON:-python3}"
EGL_PKGS=(libegl1 libopengl0 libgl1-mesa-dri)

missing=()
for p in "${EGL_PKGS[@]}"; do
  dpkg-query -W -f='${Status}' "$p" 2>/dev/null | grep -q "install ok installed" || missing+=("$p")
done
if ((${#missing[@]})); then
  if [[ $(id -u) -eq 0 ]] && command -v apt-get >/dev/null; then
    echo "[bootstrap] installing EGL libraries: ${missing[*]}"
    apt-get update -qq && DEBIAN_FRONTEND=noninteractive apt-get install -y -qq "${missing[@]}" >/dev/null
  else
    echo "[bootstrap] ERROR: missing system packages for offscreen rendering: ${missing[*]}" >&2
    echo "[bootstrap] run as root:  apt-get install ${missing[*]}   (or: sudo bash scripts/bootstrap.sh)" >&2
    exit 1
  fi
fi

"$PY" -c 'import sys; sys.exit(sys.version_info < (3, 11))' || {
  echo "[bootstrap] ERROR: Python >= 3.11 is required; set PYTHON=/path/to/python3.11" >&2; exit 1; }

stamp="$VENV/.sncbf-setup-stamp"
want="$(cat "$ROOT/pyproject.toml" "$ROOT/requirements.lock" | sha256sum | cut -d' ' -f1)"
if [[ -f "$stamp" && "$(cat "$stamp")" == "$want" ]]; then
  exit 0
fi
[[ -x "$VENV/bin/python" ]] || { echo "[bootstrap] creating $VENV"; "$PY" -m venv "$VENV"; }
echo "[bootstrap] installing pinned packages (torch 2.13.0 CPU first)"
# torch first and pinned: an unpinned torch would pull a multi-GB CUDA build.
"$VENV/bin/pip" install -q --disable-pip-version-check torch==2.13.0
"$VENV/bin/pip" install -q --disable-pip-version-check -r "$ROOT/requirements.lock"
"$VENV/bin/pip" install -q --disable-pip-version-check --no-deps -e "$ROOT"
echo "$want" > "$stamp"
