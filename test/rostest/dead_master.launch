<!-- The race whose master dies (test/rostest/test_dead_master_ros.py starts rosmaster itself, then this
     launch file, kills the master mid-race, later kills two of the EV's nodes and starts a new master):
     not a rostest, because a rostest's roslaunch owns its master and ends when the master does. -->
<launch>
  <arg name="out" doc="the observer's JSON file"/>
  <include file="$(find kmdkl_racing)/launch/sim_race.launch">
    <arg name="predictor" value="kmdkl"/>
    <arg name="policy" value="aggressive"/>
    <arg name="monitor" value="false"/>
    <arg name="real_time_factor" value="0.5"/>
    <arg name="max_wall_time" value="0.08"/>
  </include>
  <node pkg="kmdkl_racing" type="dead_master_check.py" name="dead_master_check" output="screen">
    <param name="out" value="$(arg out)"/>
  </node>
</launch>
