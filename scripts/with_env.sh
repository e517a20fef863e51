#!/usr/bin/env bash
# Run a command inside the workspace environment: the project's virtual environment
# (ROS 2 from PyPI wheels) and the colcon install/ overlay, with DDS discovery kept on
# this machine. With --venv-only the overlay is left out (used to build it).
#
# Usage: scripts/with_env.sh [--venv-only] COMMAND [ARGS...]
top="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
overlay=1
if [ "${1:-}" = "--venv-only" ]; then overlay=0; shift; fi
set +u
# shellcheck disable=SC1091
. "$top/.venv/local_setup.bash"
if [ "$overlay" = 1 ]; then
  # shellcheck disable=SC1091
  . "$top/install/setup.bash"
fi
export ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST
export CMAKE_PREFIX_PATH="$top/.venv${CMAKE_PREFIX_PATH:+:$CMAKE_PREFIX_PATH}"
exec "$@"
