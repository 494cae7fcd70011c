<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>bbh_system_tests</name>
  <version>0.1.0</version>
  <description>System tests: run the bbh node graph as separate processes and check the rosbag2 recordings.</description>
  <maintainer email="bbh@example.org">bbh developers</maintainer>
  <license>Apache-2.0</license>
  <test_depend>bbh_sim</test_depend>
  <test_depend>bbh_hw</test_depend>
  <test_depend>bbh_control</test_depend>
  <test_depend>bbh_tools</test_depend>
  <test_depend>bbh_core</test_depend>
  <test_depend>python3-pytest</test_depend>
  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
