# ROS 2 Jazzy (apt's ROS, Ubuntu 24.04) with the eyehand workspace colcon-built and sourced:
# the same nodes as in the venv, on apt's rclpy and Jazzy's default middleware (rmw_fastrtps_cpp).
#   docker build -f docker/Dockerfile -t eyehand:jazzy .
#   docker run --rm -it eyehand:jazzy ros2 run eyehand_sim sim_node
FROM ros:jazzy-ros-base

SHELL ["/bin/bash", "-c"]
ENV DEBIAN_FRONTEND=noninteractive PIP_BREAK_SYSTEM_PACKAGES=1 PIP_DISABLE_PIP_VERSION_CHECK=1

RUN apt-get update && apt-get install -y --no-install-recommends \
      build-essential python3-pip python3-numpy \
      ros-jazzy-sensor-msgs ros-jazzy-trajectory-msgs ros-jazzy-rosgraph-msgs \
      ros-jazzy-rosbag2-storage-mcap ros-jazzy-ros2bag \
    && rm -rf /var/lib/apt/lists/*

# pybullet has no wheel for Python 3.12 (Ubuntu 24.04): pip compiles it (~15 min).
COPY docker/requirements-jazzy.txt /tmp/requirements-jazzy.txt
RUN python3 -m pip install --no-cache-dir --ignore-installed -r /tmp/requirements-jazzy.txt

WORKDIR /eyehand
COPY ros2_ws/src ros2_ws/src
RUN source /opt/ros/jazzy/setup.bash \
    && cd ros2_ws && colcon build --symlink-install --event-handlers console_direct-

RUN echo 'source /opt/ros/jazzy/setup.bash && source /eyehand/ros2_ws/install/setup.bash' >> /etc/bash.bashrc
COPY docker/entrypoint.sh /entrypoint.sh
ENTRYPOINT ["/entrypoint.sh"]
CMD ["bash"]
