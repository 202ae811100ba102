#!/usr/bin/env bash
# The main job on a bundled default: builds .venv if needed, then runs the demo.
set -euo pipefail
root=$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)
cd "$root"
tools/setup_env.sh >&2
exec .venv/bin/stc inspect "$(.venv/bin/python -c 'from space_time_sketch.stc_core.stroke_file import package_data_path; print(package_data_path("strokes", "path.json"))')" "$@"
