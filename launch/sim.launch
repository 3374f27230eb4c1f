<!-- The simulator of both cars and their sensors (scripts/sim_node), the clock of the race.
     Settings in config/sim_node.yaml; override any of them with a <rosparam> in an including file.
     use_sim_time: the node publishes /clock and every node follows simulated time. -->
<launch>
  <!-- numpy's OpenBLAS, multi-threaded, takes ~170 ms instead of 0.2 ms for the MPCC's small
       eigen-decompositions when the cores are busy (numpy 1.24, the cars' pin): one thread -->
  <env name="OPENBLAS_NUM_THREADS" value="1"/>
  <arg name="use_sim_time" default="true"/>
  <arg name="config" default="$(find kmdkl_racing)/config/sim_node.yaml"/>
  <arg name="seed" default="0" doc="sensor noise, and what the profile draws (plant, process noise)"/>
  <arg name="profile" default="ideal" doc="simulation profile of config/sim.yaml: its plant and actuation parts act here"/>
  <arg name="real_time_factor" default="" doc="sim-time seconds per wall second (default: the config's)"/>
  <arg name="input" default="" doc="command or ackermann: what drives the cars (default: the config's)"/>
  <param name="/use_sim_time" value="$(arg use_sim_time)"/>
  <node pkg="kmdkl_racing" type="sim_node" name="sim" output="screen" required="true">
    <rosparam command="load" file="$(arg config)"/>
    <param name="seed" value="$(arg seed)"/>
    <param name="sim_profile" value="$(arg profile)"/>
    <param if="$(eval real_time_factor != '')" name="real_time_factor" value="$(arg real_time_factor)"/>
    <param if="$(eval input != '')" name="input" value="$(arg input)"/>
  </node>
</launch>
