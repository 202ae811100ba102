#!/usr/bin/env bash
# mypy on the package under its real name (the repo root *is* space_time_sketch, whatever
# the clone's folder is called): strict on stc_core, standard on the Blender side.
set -euo pipefail
root=$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)
tmp=$(mktemp -d)
trap 'rm -rf "$tmp"' EXIT
ln -s "$root" "$tmp/space_time_sketch"
cd "$tmp"
export MYPYPATH="$tmp"
"$root/.venv/bin/mypy" --config-file "$root/pyproject.toml" --cache-dir "$root/.mypy_cache" \
  -p space_time_sketch.stc_core
"$root/.venv/bin/mypy" --config-file "$root/pyproject.toml" --cache-dir "$root/.mypy_cache" \
  -p space_time_sketch.addon -p space_time_sketch.operators -p space_time_sketch.panels
