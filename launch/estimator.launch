<!-- One car's state estimation: the GTSAM estimator, the state exchange with the other car, the lap
     timer and the car's robot model. Included by the car launch files; runs in the car's namespace.
       /<car>/tracked_pose, /<car>/imu, /<car>/wheel_odom  ->  estimator  ->  /<car>/odom, /<car>/state
       /<other>/state (each of others)  ->  state_exchange  ->  /<car>/opponent/state (car_id: whose)
       /<car>/state  ->  lap_timer  ->  /<car>/laps, /<car>/lap_marker
       tf: map -> <car>/odom -> <car>/base_link (estimator), base_link -> chassis, wheels, imu_link (robot_state_publisher)
     With several other cars (others:=opp,opp2) one state_exchange checks and republishes them all.
     The car's configuration is the directory car_config (default config/cars/<car>): its nodes.yaml
     is loaded into the car's namespace (every node's settings on the parameter server; an argument
     below that is set overrides its value), its vehicle.yaml and estimator.yaml are used.
     On the real car remap the sensor topics with the *_topic args (e.g. pose_topic:=/tracked_pose).
     The estimator, the state exchange and the lap timer are respawned if they die (the others degrade meanwhile:
     docs/operations/faults.md). -->
<launch>
  <arg name="car" default="ego" doc="the car's name: its namespace and tf prefix (any name)"/>
  <arg name="other" default="opp" doc="the other car, whose state this car receives"/>
  <arg name="others" default="$(arg other)"
       doc="every other car whose state this car receives, comma separated (opp,opp2: several opponents)"/>
  <arg name="car_config" default="$(find kmdkl_racing)/config/cars/$(arg car)"
       doc="the car's configuration directory (nodes.yaml, vehicle.yaml, estimator.yaml)"/>
  <arg name="config" default="$(arg car_config)/estimator.yaml" doc="estimator YAML"/>
  <arg name="vehicle" default="$(arg car_config)/vehicle.yaml" doc="vehicle YAML (the URDF's dimensions)"/>
  <arg name="track" default="$(find kmdkl_racing)/config/tracks/l_shape.yaml"/>
  <arg name="frame_id" default="" doc="map frame (default: the car's nodes.yaml)"/>
  <arg name="rate" default="" doc="Hz at which odom, state and tf are published (default: the car's nodes.yaml)"/>
  <arg name="pose_topic" default="tracked_pose"/>
  <arg name="imu_topic" default="imu"/>
  <arg name="wheel_topic" default="wheel_odom"/>
  <arg name="stale_after" default="" doc="s without a valid state of the other car before it is stale (default: nodes.yaml)"/>
  <arg name="diagnostic_period" default="" doc="s between diagnostics updates (default: nodes.yaml)"/>
  <arg name="description" default="true"
       doc="load the car's URDF (robot_description) and run robot_state_publisher (base_link, chassis, wheels, imu_link on /tf_static)"/>
  <arg name="imu_mount" default="0 0 0 0 0 0" doc="x y z roll pitch yaw of the IMU in base_link (the URDF's imu_link)"/>
  <arg name="tracked_frame" default="" doc="frame whose pose the localisation reports (default: base_link)"/>
  <arg name="lap_timer" default="true" doc="time the car's laps from its estimated state (laps, lap_marker)"/>
  <arg name="other_state_topic" default="/$(arg other)/state" doc="where the other car's state arrives"/>
  <arg name="other_state_publishers" default=""
       doc="node(s), comma separated, whose state the state exchange takes (default: nodes.yaml's, the other car's estimator; a relay in between must be named)"/>
  <arg name="sensor_publishers" default=""
       doc="node(s), comma separated, allowed to publish the sensors (default: nodes.yaml's, anyone; in simulation /sim)"/>
  <arg name="sim_profile" default="" doc="in simulation, config/sim.yaml's profile: with its exchange part the received states are delayed and dropped as over Wi-Fi (from link_seed)"/>
  <arg name="link_seed" default="0"/>
  <arg name="realtime" default="true" doc="false: the estimator, MPCC and predictor at normal priority instead of their SCHED_FIFO realtime_priority (config/nodes.yaml)"/>

  <group ns="$(arg car)">
    <rosparam command="load" file="$(arg car_config)/nodes.yaml"/>
    <param if="$(arg description)" name="robot_description"
           command="$(find kmdkl_racing)/scripts/car_description --car $(arg car) --vehicle $(arg vehicle) --imu '$(arg imu_mount)'"/>
    <node if="$(arg description)" pkg="robot_state_publisher" type="robot_state_publisher" name="robot_state_publisher"/>
    <node pkg="kmdkl_racing" type="estimator_node" name="estimator" output="screen" respawn="true" respawn_delay="1">
      <param name="car_id" value="$(arg car)"/>
      <param name="config" value="$(arg config)"/>
      <param name="track" value="$(arg track)"/>
      <param if="$(eval frame_id != '')" name="frame_id" value="$(arg frame_id)"/>
      <param if="$(eval rate != '')" name="rate" value="$(arg rate)"/>
      <param if="$(eval diagnostic_period != '')" name="diagnostic_period" value="$(arg diagnostic_period)"/>
      <param name="tracked_frame" value="$(arg tracked_frame)"/>
      <param unless="$(arg realtime)" name="realtime_priority" value="0"/>
      <remap from="tracked_pose" to="$(arg pose_topic)"/>
      <remap from="imu" to="$(arg imu_topic)"/>
      <remap from="wheel_odom" to="$(arg wheel_topic)"/>
      <rosparam if="$(eval sensor_publishers != '')" param="inputs" subst_value="true">
        pose: {publishers: [$(arg sensor_publishers)]}
        imu: {publishers: [$(arg sensor_publishers)]}
        wheel: {publishers: [$(arg sensor_publishers)]}
      </rosparam>
    </node>
    <node if="$(arg lap_timer)" pkg="kmdkl_racing" type="lap_timer" name="lap_timer" output="screen" respawn="true"
          respawn_delay="1">
      <param name="track" value="$(arg track)"/>
    </node>
    <node pkg="kmdkl_racing" type="state_exchange" name="state_exchange" output="screen" respawn="true"
          respawn_delay="1">
      <param name="car_id" value="$(arg car)"/>
      <param name="others" value="$(arg others)"/>
      <param if="$(eval stale_after != '')" name="stale_after" value="$(arg stale_after)"/>
      <param if="$(eval sim_profile != '')" name="sim_profile" value="$(arg sim_profile)"/>
      <param if="$(eval sim_profile != '')" name="link_seed" value="$(arg link_seed)"/>
      <param if="$(eval diagnostic_period != '')" name="diagnostic_period" value="$(arg diagnostic_period)"/>
      <remap from="/$(arg other)/state" to="$(arg other_state_topic)"/>
      <rosparam if="$(eval other_state_publishers != '')" param="inputs" subst_value="true">
        state: {publishers: [$(arg other_state_publishers)]}
      </rosparam>
    </node>
  </group>
</launch>
