# Sourced by every project script: the one place that fixes the ROS environment.
# shellcheck shell=bash
CRANE_ROOT="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
export CRANE_ROOT
# Hard rule: DDS discovery never leaves this machine.
export ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST
# Fast DDS: more announcements at a participant's start, so processes started together
# find each other in about a second, not at the next 3 s announcement (the file says why).
export FASTRTPS_DEFAULT_PROFILES_FILE="${FASTRTPS_DEFAULT_PROFILES_FILE:-$CRANE_ROOT/crane_msgs_py/config/fastdds_discovery.xml}"
# ROS_DOMAIN_ID: the Python scripts that start nodes lock a free one when it is not set
# (crane_msgs_py.runtime.domain), the test session too (test/conftest.py).
export PYTHONUNBUFFERED=1
export MPLBACKEND=Agg

crane_activate() {
  # Activate the venv and the colcon install space (needs scripts/setup first).
  # shellcheck disable=SC1091
  source "$CRANE_ROOT/.venv/bin/activate"
  # colcon's setup scripts read unset variables; relax nounset while sourcing.
  set +u
  # shellcheck disable=SC1091
  source "$CRANE_ROOT/install/setup.bash"
  set -u
}
