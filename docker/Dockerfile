# For users with Docker: the stack on a native ROS 2 Jazzy base image.
# Build from the repository root:  docker build -f docker/Dockerfile -t bite_transfer .
# The Python pins are the same as requirements.txt (tests/test_docker_pins.py checks them);
# ROS 2 itself (rclpy, messages, colcon, ament) comes from the base image's apt packages.
FROM ros:jazzy

RUN apt-get update && apt-get install -y --no-install-recommends \
      python3-pip python3-venv libusb-1.0-0 libgl1 libgomp1 \
      ros-jazzy-shape-msgs ros-jazzy-trajectory-msgs ros-jazzy-visualization-msgs \
      ros-jazzy-diagnostic-msgs ros-jazzy-std-srvs \
    && rm -rf /var/lib/apt/lists/*

# Same pins as requirements.txt, for the libraries the ROS base image does not provide.
RUN python3 -m pip install --break-system-packages --no-cache-dir \
      torch==2.13.0 --index-url https://download.pytorch.org/whl/cpu && \
    python3 -m pip install --break-system-packages --no-cache-dir \
      pybullet==3.2.7 \
      trimesh==5.2.4 \
      python-fcl==0.7.0.11 \
      manifold3d==3.5.4 \
      kmedoids==0.5.5 \
      ompl==2.0.1 \
      open3d==0.20.0 \
      opencv-python-headless==5.1.0.95 \
      rosbags==0.11.9 \
      mcap==1.6.0 \
      zstandard==0.26.0 \
      matplotlib==3.11.2 \
      scipy==1.17.1 \
      tqdm==4.70.1 \
      psutil==7.2.2 \
      pytest==9.2.0 \
      pytest-timeout==2.4.0 \
      ruff==0.17.7 \
      import-linter==2.16 \
      grimp==3.21 \
      absl-py==2.5.1 \
      flatbuffers==26.12.11 \
      protobuf==4.25.9 && \
    python3 -m pip install --break-system-packages --no-cache-dir --no-deps mediapipe==0.10.14

WORKDIR /ws
COPY ros2_ws/src /ws/src
RUN . /opt/ros/jazzy/setup.sh && colcon build --symlink-install
RUN echo 'source /opt/ros/jazzy/setup.bash && source /ws/install/setup.bash && export ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST' >> /root/.bashrc
CMD ["bash"]
