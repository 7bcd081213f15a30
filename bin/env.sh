# Sourced by bin/sccdc and bin/test after bin/bootstrap: the environment colcon's setup
# script describes (message libraries on LD_LIBRARY_PATH, packages on PYTHONPATH).
_sccdc_root="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
export AMENT_PREFIX_PATH="$_sccdc_root/.venv${AMENT_PREFIX_PATH:+:$AMENT_PREFIX_PATH}"
# shellcheck disable=SC1091
. "$_sccdc_root/.venv/bin/activate"
# colcon's setup scripts reference unset variables; relax nounset while sourcing
_sccdc_u=$-; set +u
. "$_sccdc_root/ros2_ws/install/setup.sh"
case $_sccdc_u in *u*) set -u;; esac
export LD_LIBRARY_PATH="$_sccdc_root/.venv/lib${LD_LIBRARY_PATH:+:$LD_LIBRARY_PATH}"
# keep the stack on this host and off other people's domains unless told otherwise
export ROS_AUTOMATIC_DISCOVERY_RANGE="${ROS_AUTOMATIC_DISCOVERY_RANGE:-LOCALHOST}"
# no ROS_DOMAIN_ID chosen: `sccdc run` then gives every run a domain of its own (it prints
# which), so two runs on one host never see each other's topics
if [ -z "${ROS_DOMAIN_ID:-}" ]; then export SCCDC_DOMAIN_PER_RUN=1; fi
export ROS_DOMAIN_ID="${ROS_DOMAIN_ID:-42}"
export MPLBACKEND="${MPLBACKEND:-Agg}"
# Python never puts the working folder (or a script's folder) on the import path: a yaml.py
# or rclpy.py in the folder a command is started from must not run (python -P, for every
# process these scripts start, the nodes included)
export PYTHONSAFEPATH=1
# Fast DDS profile (config/dds/fastdds_udp_only.xml: UDPv4, no shared memory) where the discovery
# range is SUBNET or SYSTEM_DEFAULT (the two-hosts test), none under LOCALHOST, the default here.
# Under LOCALHOST rmw_fastrtps (Jazzy, its participant.cpp) adds shared memory and a UDPv4 transport
# of its own to the profile's, and that transport sends every announcement of a participant (every
# 3 s) to the discovery ports of 32 participant ids on 127.0.0.1; with the profile's UDPv4 beside
# it each announcement was 64 sendto calls, without it 32 (strace of a node, bench/announce_sends.py,
# 2026-12-23). On one host the stack runs over shared memory either way: a node's participant makes
# fastrtps_port* files in /dev/shm (checked 2026-12-18), and the three-process loop ran 1.17x faster
# that way than over UDP only (bench/transport_ab.py, 2026-12-18; README, The ROS 2 stack).
if [ "$ROS_AUTOMATIC_DISCOVERY_RANGE" != LOCALHOST ]; then
  export FASTRTPS_DEFAULT_PROFILES_FILE="${FASTRTPS_DEFAULT_PROFILES_FILE:-$_sccdc_root/config/dds/fastdds_udp_only.xml}"
fi
unset _sccdc_u
