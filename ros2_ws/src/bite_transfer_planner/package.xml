<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>bite_transfer_planner</name>
  <version>0.1.0</version>
  <description>Comfort- and efficiency-aware bite-transfer planner (goal sampling, k-medoids, h-BiRRT) and the planner node.</description>
  <maintainer email="maintainers@bite-transfer.dev">Bite Transfer Maintainers</maintainer>
  <license>Apache-2.0</license>

  <!-- Every dependency its code imports, as rosdep keys (tests/test_package_deps.py checks it).
       ROS only in nodes/, ros/ and cli/ (pyproject.toml's import-linter contracts). -->
  <exec_depend>bite_transfer_core</exec_depend>
  <exec_depend>bite_transfer_msgs</exec_depend>
  <exec_depend>rclpy</exec_depend>
  <exec_depend>builtin_interfaces</exec_depend>
  <exec_depend>rcl_interfaces</exec_depend>
  <exec_depend>ament_index_python</exec_depend>
  <exec_depend>geometry_msgs</exec_depend>
  <exec_depend>sensor_msgs</exec_depend>
  <exec_depend>shape_msgs</exec_depend>
  <exec_depend>std_msgs</exec_depend>
  <exec_depend>trajectory_msgs</exec_depend>
  <exec_depend>visualization_msgs</exec_depend>
  <exec_depend>python3-numpy</exec_depend>
  <exec_depend>python3-scipy</exec_depend>
  <exec_depend>python3-matplotlib</exec_depend>
  <exec_depend>python3-tqdm</exec_depend>
  <!-- pip-only libraries (rosdep pip keys) -->
  <exec_depend>python3-trimesh-pip</exec_depend>
  <exec_depend>python3-pybullet-pip</exec_depend>
  <exec_depend>python3-fcl-pip</exec_depend>
  <exec_depend>python3-kmedoids-pip</exec_depend>
  <exec_depend>python3-torch-pip</exec_depend>
  <exec_depend>python3-psutil</exec_depend>   <!-- bench/dataset.py: the memory of the generator -->
  <exec_depend>python3-ray-pip</exec_depend>   <!-- the ray engine only (engines.py) -->
  <exec_depend>python3-ompl-pip</exec_depend>   <!-- the benchmark's peer only (bench/peer_ompl.py) -->

  <test_depend>builtin_interfaces</test_depend>
  <test_depend>python3-pytest</test_depend>
  <test_depend>python3-yaml</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
