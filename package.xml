<?xml version="1.0"?>
<package format="3">
  <name>kmdkl_racing</name>
  <version>0.7.0</version>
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
  <!-- reading and writing lz4-compressed bags (record.launch compress:=true) -->
  <exec_depend>roslz4</exec_depend>
  <exec_depend>roslaunch</exec_depend>
  <exec_depend>rosgraph_msgs</exec_depend>
  <exec_depend>diagnostic_updater</exec_depend>
  <exec_depend>tf2_ros</exec_depend>
  <exec_depend>tf2_msgs</exec_depend>
  <exec_depend>robot_state_publisher</exec_depend>
  <!-- the VESC stack's command; without a system package `make build` generates it in .ws/ -->
  <exec_depend>ackermann_msgs</exec_depend>
  <!-- the base station (launch/base_station.launch): rviz, the diagnostics and the reconfigure GUI -->
  <exec_depend>rviz</exec_depend>
  <exec_depend>diagnostic_aggregator</exec_depend>
  <exec_depend>rqt_robot_monitor</exec_depend>
  <exec_depend>rqt_reconfigure</exec_depend>
  <!-- Python libraries: rosdistro keys, and rosdep/kmdkl_racing.yaml for the pip-only ones
       (versions: requirements-car.txt, requirements.txt) -->
  <exec_depend>python3-numpy</exec_depend>
  <exec_depend>python3-scipy</exec_depend>
  <exec_depend>python3-yaml</exec_depend>
  <exec_depend>python3-matplotlib</exec_depend>
  <exec_depend>python3-tqdm</exec_depend>
  <exec_depend>casadi-pip</exec_depend>
  <exec_depend>python3-torch-pip</exec_depend>
  <exec_depend>python3-gpytorch-pip</exec_depend>
  <exec_depend>python3-gtsam-pip</exec_depend>
  <!-- bags without ROS (a laptop analysing a car's recordings) -->
  <exec_depend>python3-rosbags-pip</exec_depend>

  <test_depend>rostest</test_depend>
  <test_depend>rosnode</test_depend>
  <test_depend>python3-pytest</test_depend>
</package>
