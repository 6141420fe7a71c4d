<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>ackermann_msgs</name>
  <version>2.0.2</version>
  <description>
    The two ROS messages of the ackermann_msgs interface (AckermannDrive and
    AckermannDriveStamped), written from their public definition so that
    vpbo's ROS 2 node and its tests can use the real message type where no
    wheel of it is published. Same package name, field names, types and order
    as the upstream interface, so nodes built against either interoperate.
  </description>
  <maintainer email="vpbo@example.org">vpbo</maintainer>
  <license>BSD-3-Clause</license>

  <buildtool_depend>ament_cmake</buildtool_depend>
  <buildtool_depend>rosidl_default_generators</buildtool_depend>
  <depend>std_msgs</depend>
  <exec_depend>rosidl_default_runtime</exec_depend>
  <member_of_group>rosidl_interface_packages</member_of_group>

  <export>
    <build_type>ament_cmake</build_type>
  </export>
</package>
