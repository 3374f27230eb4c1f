<!-- rosbag record of exactly what rebuilds a dataset (`kmdkl-racing extract-bag`) and replays
     the predictor: both cars' states (own and as exchanged), plans, predictions, commands,
     and the simulator's ground truth when there is one.
       roslaunch kmdkl_racing record.launch bag:=$HOME/bags/race_01 -->
<launch>
  <arg name="bag" default="kmdkl_race" doc="bag path without .bag (relative to ROS_HOME or absolute)"/>
  <arg name="ego" default="ego"/>
  <arg name="opp" default="opp"/>
  <node pkg="rosbag" type="record" name="record" output="screen"
        args="-O $(arg bag)
              /$(arg ego)/state /$(arg opp)/state
              /$(arg ego)/opponent/state /$(arg opp)/opponent/state
              /$(arg ego)/plan /$(arg opp)/plan
              /$(arg ego)/opponent/prediction
              /$(arg ego)/command /$(arg opp)/command
              /sim/$(arg ego)/ground_truth /sim/$(arg opp)/ground_truth
              /sim/collisions"/>
</launch>
