# Source this file (bash) before any project command: `source env.sh`.
# It activates the project's virtual environment, sources the colcon workspace and keeps
# DDS discovery on this machine. Tests choose their own ROS_DOMAIN_ID.
_bt_root="$(cd "$(dirname "${BASH_SOURCE[0]}")" && pwd)"
if [ ! -f "$_bt_root/.venv/bin/activate" ]; then
  echo "env.sh: $_bt_root/.venv is missing: run 'make setup' first" >&2
  return 1 2>/dev/null || exit 1
fi
# shellcheck disable=SC1091
source "$_bt_root/.venv/bin/activate"
export BITE_TRANSFER_ROOT="$_bt_root"
# The ROS wheels live in the venv prefix: colcon, ament and rclpy find packages there.
export AMENT_PREFIX_PATH="$VIRTUAL_ENV${AMENT_PREFIX_PATH:+:$AMENT_PREFIX_PATH}"
export CMAKE_PREFIX_PATH="$VIRTUAL_ENV${CMAKE_PREFIX_PATH:+:$CMAKE_PREFIX_PATH}"
if [ -f "$_bt_root/ros2_ws/install/setup.bash" ]; then
  # shellcheck disable=SC1091
  source "$_bt_root/ros2_ws/install/setup.bash"
fi
# DDS must stay on loopback (Fast DDS multicasts on the LAN by default).
export ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST
export RMW_IMPLEMENTATION="${RMW_IMPLEMENTATION:-rmw_fastrtps_cpp}"
export PYTHONDONTWRITEBYTECODE=1
unset _bt_root
