#!/usr/bin/env bash
# The main job on a bundled default: builds .venv if needed, then `stc demo`:
# a dragon built in code, the bundled strokes baked onto it, .blend files and
# previews in ./stc-demo (or the folder given with --output-dir).
set -euo pipefail
root=$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)
cd "$root"
tools/setup_env.sh >&2
exec .venv/bin/stc demo "$@"
