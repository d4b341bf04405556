<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>exo_bringup</name>
  <version>0.1.0</version>
  <description>Graph runner, parameter YAMLs, launch files, bag recorder/replay and analysis CLI.</description>
  <maintainer email="maintainers@exo-control.org">exo-control maintainers</maintainer>
  <license>Apache-2.0</license>

  <exec_depend>rclpy</exec_depend>
  <exec_depend>std_msgs</exec_depend>
  <exec_depend>std_srvs</exec_depend>
  <exec_depend>rosgraph_msgs</exec_depend>
  <exec_depend>rcl_interfaces</exec_depend>
  <exec_depend>builtin_interfaces</exec_depend>
  <exec_depend>exo_msgs</exec_depend>
  <exec_depend>exo_safety</exec_depend>
  <exec_depend>python3-numpy</exec_depend>
  <exec_depend>python3-matplotlib</exec_depend>
  <exec_depend>python3-yaml</exec_depend>
  <exec_depend>python3-tqdm</exec_depend>
  <exec_depend>python3-scipy</exec_depend>
  <exec_depend>python3-rosbags</exec_depend>
  <exec_depend>python3-ruamel.yaml</exec_depend>
  <exec_depend>ament_index_python</exec_depend>
  <exec_depend>launch</exec_depend>
  <exec_depend>launch_ros</exec_depend>
  <!-- no rosdep keys (README, "Lab PC"): pip install control foxglove-sdk -->
  <exec_depend>exo_plant_sim</exec_depend>
  <exec_depend>exo_low_level</exec_depend>
  <exec_depend>exo_high_level</exec_depend>
  <exec_depend>exo_metabolic</exec_depend>

  <test_depend>python3-pytest</test_depend>
  <test_depend>python3-hypothesis</test_depend>
  <!-- test only, no rosdep key: pip install websockets -->

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
