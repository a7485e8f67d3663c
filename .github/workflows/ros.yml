# Builds and tests the package in ROS 2 Jazzy (Ubuntu 24.04), where rclpy exists, so that the
# node tests (skipped off ROS) and the ament linters run too.
name: ros2-jazzy

on:
  push:
  pull_request:

jobs:
  colcon:
    runs-on: ubuntu-24.04
    container: ros:jazzy
    env:
      # rosdep installs the pip keys (mcap-ros2-support, rosbags) next to apt's Python.
      PIP_BREAK_SYSTEM_PACKAGES: '1'
      ROS_AUTOMATIC_DISCOVERY_RANGE: LOCALHOST
      ROS_PYTHON_CHECK_FIELDS: '1'
    defaults:
      run:
        shell: bash
    steps:
      - uses: actions/checkout@v4
        with:
          path: ws/src/joint_limits_qp
      - name: Install dependencies with rosdep
        working-directory: ws
        run: |
          apt-get update
          rosdep update --rosdistro jazzy
          rosdep install --from-paths src --ignore-src -y --rosdistro jazzy
      - name: colcon build
        working-directory: ws
        run: |
          source /opt/ros/jazzy/setup.bash
          colcon build --symlink-install --event-handlers console_direct+
      - name: colcon test
        working-directory: ws
        run: |
          source /opt/ros/jazzy/setup.bash
          source install/setup.bash
          colcon test --event-handlers console_direct+ --return-code-on-test-failure
          colcon test-result --verbose
