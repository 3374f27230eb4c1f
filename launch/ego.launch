<!-- Everything the ego car (EV) runs: state estimation and exchange, the opponent predictor
     and the MPCC. On the real car (sim:=false) the MPCC's command goes to the VESC stack
     through ackermann_adapter; in simulation sim_node takes the MPCC's command, or with
     ackermann:=true the adapter's drive, as on the car.
     Every node is respawned if it dies; meanwhile the others degrade (docs/operations/faults.md).
       roslaunch kmdkl_racing ego.launch pose_topic:=/tracked_pose predictor:=kmdkl -->
<launch>
  <!-- numpy's OpenBLAS, multi-threaded, takes ~170 ms instead of 0.2 ms for the MPCC's small
       eigen-decompositions when the cores are busy (numpy 1.24, the cars' pin): one thread -->
  <env name="OPENBLAS_NUM_THREADS" value="1"/>
  <arg name="car" default="ego" doc="the car's name: its namespace, tf prefix and, by default, configuration (any name)"/>
  <arg name="car_config" default="$(find kmdkl_racing)/config/cars/$(arg car)"
       doc="the car's configuration directory (config/cars/&lt;car&gt;: nodes.yaml, vehicle.yaml, estimator.yaml, mpcc.yaml)"/>
  <arg name="other" default="opp" doc="the opponent car's namespace"/>
  <arg name="others" default="$(arg other)"
       doc="every opponent car, comma separated (opp,opp2: several opponents, each predicted and avoided; other is the first)"/>
  <arg name="sim" default="false" doc="true: sensors and actuation come from sim_node"/>
  <arg name="predictor" default="kmdkl" doc="kmdkl, dkl, gpr, dnn, cav or nmpc"/>
  <arg name="model_dir" default="" doc="model directory (default: config/predictor.yaml's)"/>
  <arg name="obstacle_k" default="" doc="obstacle ellipse k (standard deviations); default: config/mpcc_ego.yaml's"/>
  <arg name="max_wall_time" default="" doc="MPCC solver time cap in s (default: the MPCC YAML's)"/>
  <arg name="backend" default="" doc="MPCC solver back end: sqp | ipopt | fatrop, each with its own iteration and time limits (default: the MPCC YAML's)"/>
  <arg name="track" default="$(find kmdkl_racing)/config/tracks/l_shape.yaml"/>
  <arg name="pose_topic" default="tracked_pose"/>
  <arg name="imu_topic" default="imu"/>
  <arg name="wheel_topic" default="wheel_odom"/>
  <arg name="ackermann" default="$(eval not sim)"
       doc="run ackermann_adapter (MPCC -> AckermannDriveStamped -> VESC); always on the car, in simulation with sim_node's input ackermann"/>
  <arg name="drive_topic" default="vesc/high_level/ackermann_cmd_mux/input/nav_0"
       doc="AckermannDriveStamped topic of the VESC stack; relative: in the car's namespace (start the VESC stack in it)"/>
  <arg name="other_state_topic" default="/$(arg other)/state" doc="where the opponent's state arrives"/>
  <arg name="other_state_publishers" default="" doc="node(s) whose opponent state the state exchange takes (default: /OTHER/estimator)"/>
  <arg name="sensor_publishers" default="$(eval '/sim' if sim else '')"
       doc="node(s) allowed to publish the sensors (simulation: /sim; on the car: config/nodes.yaml's, or the drivers' names)"/>
  <arg name="sim_profile" default="" doc="in simulation, config/sim.yaml's profile: its exchange part is emulated on the received states (from seed)"/>
  <arg name="seed" default="0" doc="the race seed of the emulated link"/>
  <arg name="realtime" default="true" doc="false: the estimator, MPCC and predictor at normal priority instead of their SCHED_FIFO realtime_priority (config/nodes.yaml)"/>

  <include file="$(find kmdkl_racing)/launch/estimator.launch">
    <arg name="car" value="$(arg car)"/>
    <arg name="other" value="$(arg other)"/>
    <arg name="others" value="$(arg others)"/>
    <arg name="car_config" value="$(arg car_config)"/>
    <arg name="track" value="$(arg track)"/>
    <arg name="pose_topic" value="$(arg pose_topic)"/>
    <arg name="imu_topic" value="$(arg imu_topic)"/>
    <arg name="wheel_topic" value="$(arg wheel_topic)"/>
    <arg name="other_state_topic" value="$(arg other_state_topic)"/>
    <arg name="other_state_publishers" value="$(arg other_state_publishers)"/>
    <arg name="sensor_publishers" value="$(arg sensor_publishers)"/>
    <arg name="sim_profile" value="$(arg sim_profile)"/>
    <arg name="link_seed" value="$(arg seed)"/>
    <arg name="realtime" value="$(arg realtime)"/>
  </include>

  <group ns="$(arg car)">
    <node pkg="kmdkl_racing" type="predictor_node" name="predictor" output="screen" respawn="true" respawn_delay="1">
      <param name="predictor" value="$(arg predictor)"/>
      <param name="model_dir" value="$(arg model_dir)"/>
      <param name="track" value="$(arg track)"/>
      <param name="other" value="$(arg other)"/>
      <param name="others" value="$(arg others)"/>
      <param unless="$(arg realtime)" name="realtime_priority" value="0"/>
      <!-- the OV's own plan, only for the privileged nmpc predictor -->
      <remap from="opponent/plan" to="/$(arg other)/plan"/>
    </node>
    <node pkg="kmdkl_racing" type="mpcc_node" name="mpcc" output="screen" respawn="true" respawn_delay="1">
      <param name="role" value="ego"/>
      <param name="other" value="$(arg other)"/>
      <param name="others" value="$(arg others)"/>
      <param name="config" value="$(arg car_config)/mpcc.yaml"/>
      <param name="vehicle" value="$(arg car_config)/vehicle.yaml"/>
      <param if="$(eval obstacle_k != '')" name="obstacle_k" value="$(arg obstacle_k)"/>
      <param name="track" value="$(arg track)"/>
      <param unless="$(arg realtime)" name="realtime_priority" value="0"/>
      <param if="$(eval max_wall_time != '')" name="max_wall_time" value="$(arg max_wall_time)"/>
      <param if="$(eval backend != '')" name="backend" value="$(arg backend)"/>
    </node>
    <node if="$(arg ackermann)" pkg="kmdkl_racing" type="ackermann_adapter" name="ackermann_adapter" output="screen"
          respawn="true" respawn_delay="1">
      <param name="vehicle" value="$(arg car_config)/vehicle.yaml"/>
      <remap from="drive" to="$(arg drive_topic)"/>
    </node>
  </group>
</launch>
