<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>bite_transfer_core</name>
  <version>0.1.0</version>
  <description>Node-free core shared by planner, perception and control: frames and constants, rigid transforms and the pose metric, food/fork/mouth geometry, the Panda+fork PyBullet model (FK, IK, link meshes).</description>
  <maintainer email="maintainers@bite-transfer.dev">Bite Transfer Maintainers</maintainer>
  <license>Apache-2.0</license>

  <!-- Every dependency its code imports, as rosdep keys (tests/test_package_deps.py checks it).
       ROS only in bite_transfer_core/ros/ (pyproject.toml's import-linter contracts). -->
  <exec_depend>rclpy</exec_depend>
  <exec_depend>builtin_interfaces</exec_depend>
  <exec_depend>rcl_interfaces</exec_depend>
  <exec_depend>geometry_msgs</exec_depend>
  <exec_depend>shape_msgs</exec_depend>
  <exec_depend>diagnostic_msgs</exec_depend>
  <exec_depend>python3-numpy</exec_depend>
  <!-- pip-only libraries (rosdep pip keys) -->
  <exec_depend>python3-trimesh-pip</exec_depend>
  <exec_depend>python3-pybullet-pip</exec_depend>
  <exec_depend>python3-manifold3d-pip</exec_depend>

  <test_depend>python3-pytest</test_depend>
  <test_depend>python3-yaml</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
