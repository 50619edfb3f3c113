# ROS 2 Jazzy with the eyehand workspace colcon-built and sourced.
#   docker build -f docker/Dockerfile -t eyehand:jazzy .
#   docker run --rm -it eyehand:jazzy ros2 run eyehand_sim sim_node
# Inside the image rclpy imports, so the nodes use the rclpy adapter and
# eyehand_msgs is the rosidl-generated package.
FROM ros:jazzy-ros-base

SHELL ["/bin/bash", "-c"]
ENV DEBIAN_FRONTEND=noninteractive PIP_BREAK_SYSTEM_PACKAGES=1 PIP_DISABLE_PIP_VERSION_CHECK=1

RUN apt-get update && apt-get install -y --no-install-recommends \
      build-essential python3-pip python3-numpy ros-jazzy-rmw-cyclonedds-cpp \
      ros-jazzy-sensor-msgs ros-jazzy-trajectory-msgs ros-jazzy-rosbag2-storage-mcap \
    && rm -rf /var/lib/apt/lists/*

# pybullet has no wheel for Python 3.12 (Ubuntu 24.04): pip compiles it (~15 min).
COPY docker/requirements-jazzy.txt /tmp/requirements-jazzy.txt
RUN python3 -m pip install --no-cache-dir --ignore-installed -r /tmp/requirements-jazzy.txt

WORKDIR /eyehand
COPY ros2_ws/src ros2_ws/src
RUN source /opt/ros/jazzy/setup.bash \
    && cd ros2_ws && colcon build --symlink-install --event-handlers console_direct-

ENV RMW_IMPLEMENTATION=rmw_cyclonedds_cpp
RUN echo 'source /opt/ros/jazzy/setup.bash && source /eyehand/ros2_ws/install/setup.bash' >> /etc/bash.bashrc
COPY docker/entrypoint.sh /entrypoint.sh
ENTRYPOINT ["/entrypoint.sh"]
CMD ["bash"]
