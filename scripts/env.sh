# Sourced by demo.sh and test.sh (after setup.sh), or by hand (`source scripts/env.sh`):
# the built workspace's environment.
ROOT="${ROOT:-$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)}"
# install/setup.bash reads unset variables (COLCON_TRACE, ...): no `set -u` around it.
set +u
# shellcheck disable=SC1091
source "$ROOT/install/setup.bash"
# It puts only this workspace on AMENT_PREFIX_PATH; add the venv, which holds the ROS wheels'
# ament index (sensor_msgs, rclpy, ...), as the underlay.
export AMENT_PREFIX_PATH="${AMENT_PREFIX_PATH:+$AMENT_PREFIX_PATH:}$ROOT/.venv"
