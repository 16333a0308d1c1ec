# Sourced by run.sh and test.sh: create or reuse the project-local virtual environment in .venv
# and install the package (editable) with everything it needs. Re-installs only when setup.py
# changed since the last install, so a second run starts at once.
set -euo pipefail
here="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
venv="$here/.venv"
py="${PYTHON:-python3}"
if [ ! -x "$venv/bin/python" ]; then
  if ! "$py" -m venv "$venv" 2>/dev/null; then
    # Debian's python3 ships venv separately.
    rm -rf "$venv"
    if command -v apt-get >/dev/null; then
      apt-get update -qq && DEBIAN_FRONTEND=noninteractive apt-get install -y -qq python3-venv python3-pip >/dev/null
    fi
    "$py" -m venv "$venv"
  fi
fi
stamp="$venv/.aioc_ros-installed"
want="$(cat "$here/setup.py" | sha256sum | cut -d' ' -f1)"
if [ ! -f "$stamp" ] || [ "$(cat "$stamp")" != "$want" ]; then
  echo "[aioc_ros] installing into $venv (first run takes about a minute)" >&2
  "$venv/bin/python" -m pip install -q --upgrade pip >/dev/null
  "$venv/bin/python" -m pip install -q -e "$here[ros,dev]"
  # Compile the solver's numba kernels into their on-disk cache once, here, rather than in
  # several test or node processes at the same time.
  "$venv/bin/python" -c "import aioc_ros.core.kernels" >&2
  echo "$want" > "$stamp"
fi
# The ROS wheels do not set the ament index path: without it get_package_share_directory fails.
export AMENT_PREFIX_PATH="$venv${AMENT_PREFIX_PATH:+:$AMENT_PREFIX_PATH}"
export PATH="$venv/bin:$PATH"
export MPLBACKEND="${MPLBACKEND:-Agg}"
