<!-- Everything the opponent car (OV) runs: state estimation and exchange and its MPCC under a
     driving policy. The OV reads the EV's plan (/<other>/plan) to block or yield (in a simulation
     profile that is not ideal, as in the headless race, only the EV's exchanged state).
       roslaunch kmdkl_racing opponent.launch policy:=passive
       roslaunch kmdkl_racing opponent.launch policy:=/path/to/my_policy.yaml -->
<launch>
  <!-- numpy's OpenBLAS, multi-threaded, takes ~170 ms instead of 0.2 ms for the MPCC's small
       eigen-decompositions when the cores are busy (numpy 1.24, the cars' pin): one thread -->
  <env name="OPENBLAS_NUM_THREADS" value="1"/>
  <arg name="car" default="opp" doc="the car's name: its namespace, tf prefix and, by default, configuration (any name)"/>
  <arg name="car_config" default="$(find kmdkl_racing)/config/cars/$(arg car)"
       doc="the car's configuration directory (config/cars/&lt;car&gt;: nodes.yaml, vehicle.yaml, estimator.yaml)"/>
  <arg name="other" default="ego" doc="the ego car's namespace"/>
  <arg name="others" default="$(arg other)"
       doc="every other car, comma separated, the ego car first (ego,opp2: an OV among several, avoiding them all)"/>
  <arg name="opponent_index" default="0" doc="the OV's number on the grid (0: the first; its drawn driver is the headless race's OV of that number)"/>
  <arg name="sim" default="false" doc="true: sensors and actuation come from sim_node"/>
  <arg name="policy" default="aggressive" doc="a shipped policy (config/mpcc_opponent_NAME.yaml) or a policy YAML file"/>
  <arg name="max_wall_time" default="" doc="MPCC solver time cap in s (default: the MPCC YAML's)"/>
  <arg name="switch" default="" doc="policy switches during the race, POLICY@SECONDS[+close][,...] (s after the MPCC's first control period with its own state; +close: from then on at the first period with another car 0-4 m behind; e.g. cooperative@15)"/>
  <arg name="backend" default="" doc="MPCC solver back end: sqp | ipopt | fatrop, each with its own iteration and time limits (default: the MPCC YAML's)"/>
  <arg name="sim_profile" default="" doc="in simulation, config/sim.yaml's profile: with its driver part the policy's parameters are drawn from driver_seed; with its exchange part the received states are delayed and dropped as over Wi-Fi, and the OV knows the EV only by them"/>
  <arg name="driver_seed" default="0"/>
  <arg name="track" default="$(find kmdkl_racing)/config/tracks/l_shape.yaml"/>
  <arg name="pose_topic" default="tracked_pose"/>
  <arg name="imu_topic" default="imu"/>
  <arg name="wheel_topic" default="wheel_odom"/>
  <arg name="ackermann" default="$(eval not sim)"
       doc="run ackermann_adapter (MPCC -> AckermannDriveStamped -> VESC); always on the car, in simulation with sim_node's input ackermann"/>
  <arg name="drive_topic" default="vesc/high_level/ackermann_cmd_mux/input/nav_0"
       doc="AckermannDriveStamped topic of the VESC stack; relative: in the car's namespace (start the VESC stack in it)"/>
  <arg name="realtime" default="true" doc="false: the estimator, MPCC and predictor at normal priority instead of their SCHED_FIFO realtime_priority (config/nodes.yaml)"/>
  <arg name="sensor_publishers" default="$(eval '/sim' if sim else '')"
       doc="node(s) allowed to publish the sensors (simulation: /sim; on the car: config/nodes.yaml's, or the drivers' names)"/>

  <include file="$(find kmdkl_racing)/launch/estimator.launch">
    <arg name="car" value="$(arg car)"/>
    <arg name="other" value="$(arg other)"/>
    <arg name="others" value="$(arg others)"/>
    <arg name="car_config" value="$(arg car_config)"/>
    <arg name="track" value="$(arg track)"/>
    <arg name="pose_topic" value="$(arg pose_topic)"/>
    <arg name="imu_topic" value="$(arg imu_topic)"/>
    <arg name="wheel_topic" value="$(arg wheel_topic)"/>
    <arg name="sim_profile" value="$(arg sim_profile)"/>
    <arg name="link_seed" value="$(arg driver_seed)"/>
    <arg name="sensor_publishers" value="$(arg sensor_publishers)"/>
    <arg name="realtime" value="$(arg realtime)"/>
  </include>

  <group ns="$(arg car)">
    <node pkg="kmdkl_racing" type="mpcc_node" name="mpcc" output="screen" respawn="true" respawn_delay="1">
      <param name="role" value="opponent"/>
      <param name="other" value="$(arg other)"/>
      <param name="others" value="$(arg others)"/>
      <param name="vehicle" value="$(arg car_config)/vehicle.yaml"/>
      <param name="policy" value="$(arg policy)"/>
      <param name="track" value="$(arg track)"/>
      <param unless="$(arg realtime)" name="realtime_priority" value="0"/>
      <param if="$(eval max_wall_time != '')" name="max_wall_time" value="$(arg max_wall_time)"/>
      <param if="$(eval backend != '')" name="backend" value="$(arg backend)"/>
      <param if="$(eval switch != '')" name="switch" value="$(arg switch)"/>
      <param name="sim_profile" value="$(arg sim_profile)"/>
      <param name="driver_seed" value="$(arg driver_seed)"/>
      <param name="opponent_index" value="$(arg opponent_index)"/>
      <remap from="opponent/plan" to="/$(arg other)/plan"/>
    </node>
    <node if="$(arg ackermann)" pkg="kmdkl_racing" type="ackermann_adapter" name="ackermann_adapter" output="screen"
          respawn="true" respawn_delay="1">
      <param name="vehicle" value="$(arg car_config)/vehicle.yaml"/>
      <remap from="drive" to="$(arg drive_topic)"/>
    </node>
  </group>
</launch>
