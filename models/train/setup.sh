#!/usr/bin/env bash
# The trainer's virtual environment, models/train/.venv, from requirements.txt. flax 0.12 needs
# Python 3.12 or newer: PYTHON names one, else the first of python3.13, python3.12, python3 that is.
set -euo pipefail
cd "$(dirname "$0")"
pick() {
  for p in ${PYTHON:-} python3.13 python3.12 python3; do
    if command -v "$p" >/dev/null 2>&1 && "$p" -c 'import sys; sys.exit(sys.version_info < (3, 12))'; then
      echo "$p"; return 0
    fi
  done
  return 1
}
py=$(pick) || { echo "models/train/setup.sh: the trainer needs Python >= 3.12 (flax 0.12); set PYTHON" >&2; exit 1; }
[ -x .venv/bin/python ] || "$py" -m venv .venv
.venv/bin/pip install -q -r requirements.txt
echo "trainer environment: models/train/.venv ($(.venv/bin/python -V))"
