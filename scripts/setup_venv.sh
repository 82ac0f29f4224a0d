#!/usr/bin/env bash
# Create (or reuse) the project's virtual environment in .venv with a Python 3.12 interpreter and install the
# package with its dev and experiments extras (the research harness runs from this checkout). Finds 3.12
# wherever it usually lives, without the user exporting anything:
#   1. $SAFARI_PYTHON, if set (a path or command name of a 3.12 interpreter);
#   2. `python3.12` on PATH (when it really runs: a pyenv shim may answer "command not found");
#   3. a pyenv-installed 3.12.x, selected for this command only;
#   4. `python3` / `python`, if either is 3.12.
# Exits non-zero with what to install when none is found. Usage (from the repository root):
#   scripts/setup_venv.sh && .venv/bin/python -m pytest -n auto --dist loadfile
#   scripts/setup_venv.sh --which     # only print the interpreter it would use (or the error)
set -euo pipefail
cd "$(dirname "$0")/.."

is_312() { "$@" -c 'import sys; sys.exit(sys.version_info[:2] != (3, 12))' >/dev/null 2>&1; }

find_python() {
  if [[ -n "${SAFARI_PYTHON:-}" ]]; then
    if is_312 "$SAFARI_PYTHON"; then echo "$SAFARI_PYTHON"; return 0; fi
    echo "SAFARI_PYTHON=$SAFARI_PYTHON is not a working Python 3.12 interpreter" >&2
    return 1
  fi
  if is_312 python3.12; then command -v python3.12; return 0; fi
  if command -v pyenv >/dev/null 2>&1; then
    local version
    version="$(pyenv versions --bare 2>/dev/null | grep -E '^3\.12(\.[0-9]+)?$' | sort -V | tail -n1 || true)"
    if [[ -n "$version" ]]; then
      local prefix
      prefix="$(pyenv prefix "$version")"
      if is_312 "$prefix/bin/python3.12"; then echo "$prefix/bin/python3.12"; return 0; fi
    fi
  fi
  for candidate in python3 python; do
    if is_312 "$candidate"; then command -v "$candidate"; return 0; fi
  done
  return 1
}

NOT_FOUND='error: Python 3.12 not found (LeRobot 0.6.1 needs Python >= 3.12; this project is tested on 3.12).
Install one of:
  - pyenv:   pyenv install 3.12        (then re-run this script; no need to select it)
  - Debian/Ubuntu: sudo apt install python3.12 python3.12-venv
  - or point SAFARI_PYTHON at an existing 3.12 interpreter:
      SAFARI_PYTHON=/path/to/python3.12 scripts/setup_venv.sh'

if [[ "${1:-}" == "--which" ]]; then
  if PYTHON="$(find_python)"; then echo "$PYTHON"; exit 0; fi
  echo "$NOT_FOUND" >&2
  exit 1
fi

if [[ -x .venv/bin/python ]] && is_312 .venv/bin/python; then
  echo "reusing .venv ($(.venv/bin/python --version))"
else
  if ! PYTHON="$(find_python)"; then
    echo "$NOT_FOUND" >&2
    exit 1
  fi
  echo "creating .venv with $PYTHON ($("$PYTHON" --version))"
  rm -rf .venv
  "$PYTHON" -m venv .venv
fi
.venv/bin/pip install -e ".[dev,experiments]"
