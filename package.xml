<?xml version="1.0"?>
<package format="3">
  <name>kmdkl_racing</name>
  <version>0.1.0</version>
  <description>
    Opponent trajectory prediction with kernel-metric deep kernel learning (KM-DKL) and
    uncertainty-aware MPCC overtaking for two 1/10-scale autonomous racecars:
    GTSAM state estimation, state exchange, predictor and MPCC nodes, and a simulator
    that reproduces the paper's experiment.
  </description>
  <maintainer email="kmdkl-racing@example.com">kmdkl_racing developers</maintainer>
  <license>BSD-3-Clause</license>

  <buildtool_depend>catkin</buildtool_depend>

  <build_depend>message_generation</build_depend>
  <build_export_depend>message_runtime</build_export_depend>
  <exec_depend>message_runtime</exec_depend>

  <depend>std_msgs</depend>
  <depend>geometry_msgs</depend>
  <depend>nav_msgs</depend>
  <depend>sensor_msgs</depend>
  <depend>visualization_msgs</depend>
  <depend>diagnostic_msgs</depend>
  <depend>dynamic_reconfigure</depend>

  <exec_depend>rospy</exec_depend>
  <exec_depend>rosbag</exec_depend>
  <exec_depend>roslaunch</exec_depend>
  <exec_depend>diagnostic_updater</exec_depend>
  <exec_depend>rosgraph_msgs</exec_depend>
  <!-- only for sim_race.launch rviz:=true; `make` does not install it (apt install rviz) -->
  <exec_depend>rviz</exec_depend>
  <exec_depend>python3-numpy</exec_depend>
  <exec_depend>python3-yaml</exec_depend>

  <test_depend>rostest</test_depend>
  <test_depend>rosnode</test_depend>
  <test_depend>python3-pytest</test_depend>
</package>
