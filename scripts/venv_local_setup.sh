# Makes the project's virtual environment (ROS 2 Jazzy from PyPI wheels) an underlay
# that colcon's install/setup.bash chains to. Copied into .venv by `make setup`.
_atm_venv_prefix="$(cd "$(dirname "${BASH_SOURCE[0]:-$0}")" && pwd)"
case ":${AMENT_PREFIX_PATH:-}:" in
  *":${_atm_venv_prefix}:"*) ;;
  *) export AMENT_PREFIX_PATH="${_atm_venv_prefix}${AMENT_PREFIX_PATH:+:${AMENT_PREFIX_PATH}}" ;;
esac
case ":${PATH}:" in
  *":${_atm_venv_prefix}/bin:"*) ;;
  *) export PATH="${_atm_venv_prefix}/bin:${PATH}" ;;
esac
export VIRTUAL_ENV="${_atm_venv_prefix}"
unset _atm_venv_prefix
# Keep DDS discovery on this machine unless the user chose otherwise.
export ROS_AUTOMATIC_DISCOVERY_RANGE="${ROS_AUTOMATIC_DISCOVERY_RANGE:-LOCALHOST}"
