<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>bite_transfer_perception</name>
  <version>0.1.0</version>
  <description>Food perception from RGB-D and mouth keypoint tracking (library and nodes).</description>
  <maintainer email="maintainers@bite-transfer.dev">Bite Transfer Maintainers</maintainer>
  <license>Apache-2.0</license>

  <!-- Every dependency its code imports, as rosdep keys (tests/test_package_deps.py checks it).
       ROS only in nodes/ and ros/ (pyproject.toml's import-linter contracts). -->
  <exec_depend>bite_transfer_core</exec_depend>
  <exec_depend>bite_transfer_msgs</exec_depend>
  <exec_depend>rclpy</exec_depend>
  <exec_depend>rcl_interfaces</exec_depend>
  <exec_depend>diagnostic_msgs</exec_depend>
  <exec_depend>geometry_msgs</exec_depend>
  <exec_depend>sensor_msgs</exec_depend>
  <exec_depend>std_msgs</exec_depend>
  <exec_depend>python3-numpy</exec_depend>
  <exec_depend>python3-scipy</exec_depend>
  <exec_depend>python3-opencv</exec_depend>
  <exec_depend>python3-yaml</exec_depend>
  <exec_depend>python3-open3d-pip</exec_depend>
  <exec_depend>python3-trimesh-pip</exec_depend>
  <exec_depend>python3-mediapipe-pip</exec_depend>
  <exec_depend>python3-threadpoolctl</exec_depend>

  <test_depend>python3-pytest</test_depend>
  <test_depend>bite_transfer_control</test_depend>
  <test_depend>python3-skimage</test_depend>
  <test_depend>python3-matplotlib</test_depend>
  <test_depend>python3-pybullet-pip</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
