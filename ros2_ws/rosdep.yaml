# rosdep rules for what sccdc needs from PyPI only (no rosdep key exists in rosdistro for these).
# Use them with:
#   echo "yaml file://$(pwd)/ros2_ws/rosdep.yaml" | sudo tee /etc/ros/rosdep/sources.list.d/50-sccdc.list
#   rosdep update && rosdep install --from-paths ros2_ws/src --ignore-src -y
# The versions the project is tested with are pinned in requirements/python.txt.
python3-rosbags-pip:
  debian:
    pip:
      packages: [rosbags]
  ubuntu:
    pip:
      packages: [rosbags]
python3-optuna-pip:
  debian:
    pip:
      packages: [optuna]
  ubuntu:
    pip:
      packages: [optuna]
python3-mujoco-pip:
  debian:
    pip:
      packages: [mujoco-core]
  ubuntu:
    pip:
      packages: [mujoco-core]
python3-distributed-pip:
  debian:
    pip:
      packages: [distributed]
  ubuntu:
    pip:
      packages: [distributed]
