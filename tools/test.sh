#!/usr/bin/env bash
# The whole test suite: environments, lint, types, core tests, then the Blender
# and extension tiers in Blender 4.5 LTS, 5.0 and 5.3. Any failure fails the run.
set -euo pipefail
root=$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)
cd "$root"

tools/setup_env.sh all

# Never let a test touch the real user config, even outside the conftest guards.
BLENDER_USER_RESOURCES=$(mktemp -d -t stc-user-XXXXXX)
export BLENDER_USER_RESOURCES
trap 'rm -rf "$BLENDER_USER_RESOURCES"' EXIT

echo "== ruff"
.venv/bin/ruff check --output-format concise .
.venv/bin/ruff format --check .
echo "== mypy"
tools/mypy.sh

# pytest exits 5 when it collected no test: that is a failure here too (set -e).
echo "== core tests (Python 3.11)"
.venv/bin/python -m pytest tests/core -q -p no:cacheprovider
echo "== doctests (stc_core)"
.venv/bin/python -m pytest -q -p no:cacheprovider --doctest-modules --pyargs space_time_sketch.stc_core

for venv in .venv-4.5 .venv .venv-5.3; do
  ver=$("$venv/bin/python" -c 'import bpy; print(bpy.app.version_string)' 2>/dev/null | tail -n 1)
  echo "== Blender tier: $venv (bpy $ver)"
  "$venv/bin/python" -m pytest tests/blender -q -p no:cacheprovider
  echo "== extension tier: $venv (bpy $ver)"
  "$venv/bin/python" -m pytest tests/extension -q -p no:cacheprovider
done
echo "== all tests passed"
