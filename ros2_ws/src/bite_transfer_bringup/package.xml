<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>bite_transfer_bringup</name>
  <version>0.1.0</version>
  <description>Whole-graph tooling of the bite-transfer stack: the bite-transfer command (run, nodes; other packages contribute verbs through the bite_transfer.verbs entry-point group, as ros2cli does).</description>
  <maintainer email="maintainers@bite-transfer.dev">Bite Transfer Maintainers</maintainer>
  <license>Apache-2.0</license>

  <exec_depend>ament_index_python</exec_depend>
  <!-- The packages whose nodes and verbs the command starts (found at run time, not imported). -->
  <exec_depend>bite_transfer_planner</exec_depend>
  <exec_depend>bite_transfer_perception</exec_depend>
  <exec_depend>bite_transfer_control</exec_depend>
  <exec_depend>bite_transfer_core</exec_depend>
  <exec_depend>bite_transfer_msgs</exec_depend>
  <exec_depend>diagnostic_msgs</exec_depend>
  <exec_depend>geometry_msgs</exec_depend>
  <exec_depend>sensor_msgs</exec_depend>
  <exec_depend>std_msgs</exec_depend>
  <exec_depend>std_srvs</exec_depend>
  <exec_depend>launch</exec_depend>
  <exec_depend>launch_ros</exec_depend>
  <exec_depend>python3-mcap-pip</exec_depend>
  <exec_depend>python3-psutil</exec_depend>
  <exec_depend>python3-rosbags-pip</exec_depend>
  <exec_depend>python3-yaml</exec_depend>
  <exec_depend>python3-starlette-pip</exec_depend>   <!-- the web app (web/server.py) -->
  <exec_depend>python3-uvicorn-pip</exec_depend>
  <exec_depend>python3-zstandard</exec_depend>
  <exec_depend>python3-matplotlib</exec_depend>
  <exec_depend>python3-opencv</exec_depend>
  <exec_depend>python3-numpy</exec_depend>
  <exec_depend>rclpy</exec_depend>
  <exec_depend>rcl_interfaces</exec_depend>
  <exec_depend>rosgraph_msgs</exec_depend>

  <test_depend>python3-pytest</test_depend>
  <test_depend>python3-playwright-pip</test_depend>
  <test_depend>python3-websockets-pip</test_depend>   <!-- test_web.py: a WebSocket client (the keepalive test) -->
  <test_depend>trajectory_msgs</test_depend>   <!-- test_demo_record.py builds a BitePlan's joint trajectory -->

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
