<!-- A simulated race on one machine: sim_node (every car's physics and sensors, the clock), every
     car's full stack (ego.launch, opponent.launch with sim:=true), the track for rviz, and
     race_monitor, which ends the race after `laps` EV laps or a major collision and writes
     `out`/result.json and race.png. Head to head by default; opponents:= races up to three OVs
     (cars opp, opp2, opp3 in grid order, each with its policy and its own drawn driver, each
     avoiding every other car; the EV predicts and avoids each within prediction_radius).
       roslaunch kmdkl_racing sim_race.launch rviz:=true policy:=passive predictor:=kmdkl
       roslaunch kmdkl_racing sim_race.launch opponents:=aggressive,passive real_time_factor:=0.5 -->
<launch>
  <arg name="ego" default="ego" doc="the EV's name (namespace, tf prefix, config/cars/&lt;name&gt;)"/>
  <arg name="opp" default="opp" doc="the OV's name"/>
  <arg name="ego_config" default="$(find kmdkl_racing)/config/cars/$(arg ego)" doc="the EV's configuration directory"/>
  <arg name="opp_config" default="$(find kmdkl_racing)/config/cars/$(arg opp)" doc="the OV's configuration directory"/>
  <arg name="opp2" default="opp2" doc="the second OV's name (opponents:= with two or three policies)"/>
  <arg name="opp3" default="opp3" doc="the third OV's name"/>
  <arg name="opp2_config" default="$(find kmdkl_racing)/config/cars/opp" doc="the second OV's configuration directory"/>
  <arg name="opp3_config" default="$(find kmdkl_racing)/config/cars/opp" doc="the third OV's configuration directory"/>
  <arg name="predictor" default="kmdkl" doc="the EV's predictor"/>
  <arg name="policy" default="aggressive" doc="the OV's driving policy: a shipped name or a policy YAML file"/>
  <arg name="opponents" default=""
       doc="several OVs: their policies (shipped names or policy files), comma separated, in grid order, at most three (empty: one OV driving policy)"/>
  <arg name="switch" default="" doc="the (first) OV's policy switches, POLICY@SECONDS[+close][,...] (e.g. cooperative@15, cooperative@8+close)"/>
  <arg name="laps" default="1" doc="the race ends after the EV's laps"/>
  <arg name="until_overtakes" default="0" doc="the race ends once the EV has completed this many overtakes (0: race the laps)"/>
  <arg name="time_limit" default="90" doc="s of simulated time after which the race ends anyway"/>
  <arg name="out" default="" doc="directory for result.json and race.png (empty: only print)"/>
  <arg name="seed" default="0" doc="sensor noise seed, and the race seed of the profile's draws"/>
  <arg name="profile" default="ideal"
       doc="simulation profile (config/sim.yaml): realistic draws the plant, the actuation and the OV's driver from seed as `kmdkl-racing race --profile realistic --seed N` does"/>
  <arg name="real_time_factor" default="" doc="sim-time seconds per wall second; below 1 gives a slow machine time to keep up"/>
  <arg name="rviz" default="false"/>
  <arg name="ackermann" default="false"
       doc="drive the cars through the car's command path: mpcc_node -> ackermann_adapter -> AckermannDriveStamped -> sim_node's VESC-like speed loop"/>
  <arg name="max_wall_time" default="" doc="MPCC solver time cap in s (scale it with 1 / real_time_factor)"/>
  <arg name="backend" default="" doc="both MPCCs' solver back end: sqp | ipopt | fatrop (default: their MPCC YAMLs')"/>
  <arg name="realtime" default="true" doc="false: the estimator, MPCC and predictor at normal priority instead of their SCHED_FIFO realtime_priority (config/nodes.yaml)"/>
  <arg name="monitor" default="true" doc="race_monitor ends the race (rostests watch it themselves)"/>
  <arg name="record" default="false" doc="also rosbag record (launch/record.launch)"/>
  <arg name="bag" default="" doc="exact bag path (without .bag) when record:=true; empty: PREFIX_date-time.bag"/>
  <arg name="bag_prefix" default="kmdkl_race" doc="bag name prefix when record:=true and bag is empty"/>
  <arg name="model_dir" default="" doc="the EV predictor's model directory (default: config/predictor.yaml's)"/>
  <arg name="ego_opponent_state_topic" default="/$(arg opp)/state"
       doc="where the EV's state exchange takes the OV's state from (a fault injector can sit between)"/>
  <arg name="ego_opponent_state_publishers" default=""
       doc="the node(s) publishing ego_opponent_state_topic, when not the OV's estimator (a fault injector's name)"/>

  <!-- the OVs: one per policy, up to three (race_monitor refuses more policies than OVs, naming them) -->
  <arg name="policies" value="$(eval opponents if opponents else policy)"/>
  <arg name="ov_count" value="$(eval min(len(policies.split(',')), 3))"/>
  <arg name="ovs" value="$(eval ','.join([opp, opp2, opp3][:ov_count]))"/>

  <include file="$(find kmdkl_racing)/launch/sim.launch">
    <arg name="seed" value="$(arg seed)"/>
    <arg name="profile" value="$(arg profile)"/>
    <arg name="real_time_factor" value="$(arg real_time_factor)"/>
    <arg name="input" value="$(eval 'ackermann' if ackermann else 'command')"/>
  </include>
  <rosparam ns="sim" param="cars" subst_value="true">[$(arg ego), $(arg ovs)]</rosparam>
  <include file="$(find kmdkl_racing)/launch/ego.launch">
    <arg name="car" value="$(arg ego)"/>
    <arg name="other" value="$(arg opp)"/>
    <arg name="others" value="$(arg ovs)"/>
    <arg name="car_config" value="$(arg ego_config)"/>
    <arg name="sim" value="true"/>
    <arg name="ackermann" value="$(arg ackermann)"/>
    <arg name="predictor" value="$(arg predictor)"/>
    <arg name="model_dir" value="$(arg model_dir)"/>
    <arg name="max_wall_time" value="$(arg max_wall_time)"/>
    <arg name="backend" value="$(arg backend)"/>
    <arg name="other_state_topic" value="$(arg ego_opponent_state_topic)"/>
    <arg name="other_state_publishers" value="$(arg ego_opponent_state_publishers)"/>
    <arg name="sim_profile" value="$(arg profile)"/>
    <arg name="seed" value="$(arg seed)"/>
    <arg name="realtime" value="$(arg realtime)"/>
  </include>
  <include file="$(find kmdkl_racing)/launch/opponent.launch">
    <arg name="car" value="$(arg opp)"/>
    <arg name="other" value="$(arg ego)"/>
    <arg name="others" value="$(eval ','.join([ego] + [opp2, opp3][:ov_count - 1]))"/>
    <arg name="car_config" value="$(arg opp_config)"/>
    <arg name="sim" value="true"/>
    <arg name="ackermann" value="$(arg ackermann)"/>
    <arg name="policy" value="$(eval policies.split(',')[0])"/>
    <arg name="switch" value="$(arg switch)"/>
    <arg name="max_wall_time" value="$(arg max_wall_time)"/>
    <arg name="backend" value="$(arg backend)"/>
    <arg name="sim_profile" value="$(arg profile)"/>
    <arg name="driver_seed" value="$(arg seed)"/>
    <arg name="realtime" value="$(arg realtime)"/>
  </include>
  <include if="$(eval ov_count >= 2)" file="$(find kmdkl_racing)/launch/opponent.launch">
    <arg name="car" value="$(arg opp2)"/>
    <arg name="other" value="$(arg ego)"/>
    <arg name="others" value="$(eval ','.join([ego, opp] + [opp3][:ov_count - 2]))"/>
    <arg name="opponent_index" value="1"/>
    <arg name="car_config" value="$(arg opp2_config)"/>
    <arg name="sim" value="true"/>
    <arg name="ackermann" value="$(arg ackermann)"/>
    <arg name="policy" value="$(eval policies.split(',')[1])"/>
    <arg name="max_wall_time" value="$(arg max_wall_time)"/>
    <arg name="backend" value="$(arg backend)"/>
    <arg name="sim_profile" value="$(arg profile)"/>
    <arg name="driver_seed" value="$(arg seed)"/>
    <arg name="realtime" value="$(arg realtime)"/>
  </include>
  <include if="$(eval ov_count >= 3)" file="$(find kmdkl_racing)/launch/opponent.launch">
    <arg name="car" value="$(arg opp3)"/>
    <arg name="other" value="$(arg ego)"/>
    <arg name="others" value="$(eval ','.join([ego, opp, opp2]))"/>
    <arg name="opponent_index" value="2"/>
    <arg name="car_config" value="$(arg opp3_config)"/>
    <arg name="sim" value="true"/>
    <arg name="ackermann" value="$(arg ackermann)"/>
    <arg name="policy" value="$(eval policies.split(',')[2])"/>
    <arg name="max_wall_time" value="$(arg max_wall_time)"/>
    <arg name="backend" value="$(arg backend)"/>
    <arg name="sim_profile" value="$(arg profile)"/>
    <arg name="driver_seed" value="$(arg seed)"/>
    <arg name="realtime" value="$(arg realtime)"/>
  </include>
  <node pkg="kmdkl_racing" type="track_publisher" name="track_publisher"/>
  <node if="$(arg monitor)" pkg="kmdkl_racing" type="race_monitor" name="race_monitor" output="screen" required="true">
    <param name="ego" value="$(arg ego)"/>
    <param name="opp" value="$(arg opp)"/>
    <param name="opponents" value="$(arg ovs)"/>
    <param name="policies" value="$(arg policies)"/>
    <param name="laps" value="$(arg laps)"/>
    <param name="until_overtakes" value="$(arg until_overtakes)"/>
    <param name="time_limit" value="$(arg time_limit)"/>
    <param name="out" value="$(arg out)"/>
    <param name="policy" value="$(arg policy)"/>
    <param name="predictor" value="$(arg predictor)"/>
    <param name="seed" value="$(arg seed)"/>
  </node>
  <include if="$(arg record)" file="$(find kmdkl_racing)/launch/record.launch">
    <arg name="bag" value="$(arg bag)"/>
    <arg name="prefix" value="$(arg bag_prefix)"/>
    <arg name="ego" value="$(arg ego)"/>
    <arg name="opp" value="$(arg opp)"/>
    <arg name="opponents" value="$(arg ovs)"/>
  </include>
  <node if="$(arg rviz)" pkg="rviz" type="rviz" name="rviz" args="-d $(find kmdkl_racing)/config/race.rviz"/>
</launch>
