#!/usr/bin/env bash
# The main job on the bundled data: sets up .venv on first use, then runs it.
set -euo pipefail
source "$(dirname "$0")/tools/venv.sh"
cd "$here"
exec python -m aioc_ros.experiments.replay "$@"
