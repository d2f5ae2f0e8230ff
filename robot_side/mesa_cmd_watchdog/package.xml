<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>mesa_cmd_watchdog</name>
  <version>0.1.0</version>
  <description>Robot-side cmd_vel relay for a TurtleBot3 driven by mesa-deploy: clamps to the firmware limits,
    publishes a stop when no command arrived for 0.3 s and on exit, reports on /diagnostics.</description>
  <maintainer email="maintainers@mesa-deploy.invalid">mesa-deploy maintainers</maintainer>
  <license>MIT</license>

  <exec_depend>rclpy</exec_depend>
  <exec_depend>geometry_msgs</exec_depend>
  <exec_depend>diagnostic_msgs</exec_depend>

  <test_depend>python3-pytest</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
