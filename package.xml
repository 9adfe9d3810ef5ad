<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>map_scorer</name>
  <version>0.1.0</version>
  <description>Keeps a vehicle's landmark map honest: scores and prunes feature-map landmarks (Berrio et al.) as a ROS 2 node beside an EKF localiser, and offline over rosbag2 recordings.</description>
  <maintainer email="maintainers@map-scorer.invalid">map_scorer maintainers</maintainer>
  <license>Apache-2.0</license>

  <!-- The node speaks DDS itself (ros2-client over rustdds) and generates its message types
       from msg/ in build.rs, so it needs no ROS package at build time. The interfaces it
       speaks are map_scorer_msgs (msg/ in this repository) and these standard ones; run
       dependencies so that a workspace holding map_scorer also holds what its peers need. -->
  <exec_depend>map_scorer_msgs</exec_depend>
  <exec_depend>std_msgs</exec_depend>
  <exec_depend>std_srvs</exec_depend>
  <exec_depend>geometry_msgs</exec_depend>
  <exec_depend>nav_msgs</exec_depend>
  <exec_depend>visualization_msgs</exec_depend>
  <exec_depend>diagnostic_msgs</exec_depend>

  <export>
    <build_type>ament_cargo</build_type>
  </export>
</package>
