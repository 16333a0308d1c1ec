#!/usr/bin/env bash
# The whole default test suite: sets up .venv on first use, then runs pytest.
# Extra arguments go to pytest (e.g. `bash test.sh -m slow` for the long runs).
set -euo pipefail
source "$(dirname "$0")/tools/venv.sh"
cd "$here"
exec python -m pytest -q "$@"
