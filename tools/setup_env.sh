#!/usr/bin/env bash
# Create or refresh the project's virtual environments. Idempotent and quick when
# nothing changed: each venv keeps a stamp of the requirements it was built from.
#
#   tools/setup_env.sh            # .venv only (Python 3.11, bpy 5.0.1, dev tools)
#   tools/setup_env.sh all        # also .venv-4.5 (bpy 4.5 LTS) and .venv-5.3 (bpy 5.3, Python 3.13)
set -euo pipefail
root=$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)
cd "$root"

py311() {
  if command -v python3.11 >/dev/null 2>&1; then command -v python3.11
  elif command -v pyenv >/dev/null 2>&1 && [ -x "$(pyenv prefix 3.11 2>/dev/null)/bin/python3.11" ]; then
    echo "$(pyenv prefix 3.11)/bin/python3.11"
  else echo "setup_env: Python 3.11 not found" >&2; exit 1; fi
}
py313() {
  if command -v pyenv >/dev/null 2>&1 && [ -x "$(pyenv prefix 3.13.0 2>/dev/null)/bin/python3.13" ]; then
    echo "$(pyenv prefix 3.13.0)/bin/python3.13"
  elif command -v python3.13 >/dev/null 2>&1; then command -v python3.13
  else echo "setup_env: Python 3.13 not found (pyenv 3.13.0 expected)" >&2; exit 1; fi
}

# make_venv DIR PYTHON REQUIREMENTS
make_venv() {
  local dir=$1 python=$2 req=$3
  local stamp="$dir/.stc-stamp"
  local want
  want=$( (cat "$req"; cat pyproject.toml; "$python" --version) | sha256sum | cut -d' ' -f1)
  if [ -f "$stamp" ] && [ "$(cat "$stamp")" = "$want" ] && [ -x "$dir/bin/python" ]; then
    echo "setup_env: $dir is up to date"
    return
  fi
  echo "setup_env: building $dir from $req"
  [ -x "$dir/bin/python" ] || "$python" -m venv "$dir"
  "$dir/bin/python" -m pip install -q --disable-pip-version-check -r "$req" 2>&1 | grep -v '^WARNING: Location' || true
  "$dir/bin/python" -m pip install -q --disable-pip-version-check --no-deps -e . 2>&1 \
    | grep -v '^WARNING: Location' || true
  # Fail loudly if the pins did not install (the pip pipes above hide its exit code).
  "$dir/bin/python" -m pip check >/dev/null 2>&1 || "$dir/bin/python" -m pip check
  "$dir/bin/python" - "$req" <<'PY'
import sys
from importlib.metadata import version
for line in open(sys.argv[1]):
    line = line.split("#")[0].strip()
    if not line:
        continue
    name, pin = line.split("==")
    got = version(name)
    if got != pin:
        sys.exit(f"setup_env: {name} is {got}, expected {pin}")
import space_time_sketch.stc_core  # noqa: F401  (the editable install works)
PY
  echo "$want" > "$stamp"
}

make_venv .venv "$(py311)" requirements/dev-3.11-bpy-5.0.txt
if [ "${1:-}" = "all" ]; then
  make_venv .venv-4.5 "$(py311)" requirements/test-3.11-bpy-4.5.txt
  make_venv .venv-5.3 "$(py313)" requirements/test-3.13-bpy-5.3.txt
fi
