# railmpc on ROS 2 Jazzy: ROS from the image's apt packages, the rest from pip (pinned), the workspace
# built with colcon. Build from the repository root:  docker build -f docker/Dockerfile -t railmpc .
FROM ros:jazzy-ros-base

RUN apt-get update \
 && apt-get install -y --no-install-recommends python3-venv python3-pip python3-colcon-common-extensions \
 && rm -rf /var/lib/apt/lists/*

# A venv that sees the apt-installed rclpy and message packages (system site packages), with the
# project's pinned pure-Python dependencies on top (docker/requirements.txt, generated from requirements.lock).
ENV VIRTUAL_ENV=/opt/railmpc-venv
RUN python3 -m venv --system-site-packages $VIRTUAL_ENV
ENV PATH=$VIRTUAL_ENV/bin:$PATH
COPY docker/requirements.txt /tmp/requirements.txt
RUN pip install --no-cache-dir -r /tmp/requirements.txt

WORKDIR /railmpc
COPY . /railmpc
RUN pip install --no-cache-dir --no-deps --config-settings editable_mode=compat -e railmpc_core \
 && for pkg in railmpc_msgs_py track_node sim_node controller_node recorder railmpc_bringup; do \
      pip install --no-cache-dir --no-deps --config-settings editable_mode=compat -e $pkg; done \
 && . /opt/ros/jazzy/setup.sh \
 && cd ros2_ws && python3 -m colcon build --symlink-install

# Every container sources ROS and the workspace; DDS discovery reaches the compose network's subnet.
RUN printf '#!/bin/bash\nset -e\n. /opt/ros/jazzy/setup.bash\n. /railmpc/ros2_ws/install/setup.bash\nexec "$@"\n' \
      > /entrypoint.sh && chmod +x /entrypoint.sh
ENTRYPOINT ["/entrypoint.sh"]
CMD ["railmpc", "--help"]
