<!-- rosbag record of everything needed to replay an incident: the estimator (both cars' raw
     sensors, their estimates, /tf and /tf_static), the predictor and the MPCC (states as
     exchanged, plans, predictions, commands to the car and to the VESC, reconfigured parameters),
     the health of every node (/diagnostics, /rosout) and, in simulation, the ground truth and
     collisions. Every topic in the cars' namespaces is recorded except rviz markers (they are
     drawn from the recorded messages), also topics that appear after the recording started.
       roslaunch kmdkl_racing record.launch                       # ~/.ros/kmdkl_race_<date-time>.bag
       roslaunch kmdkl_racing record.launch prefix:=$HOME/bags/race lz4:=true split_size:=1024
       roslaunch kmdkl_racing record.launch opponents:=opp,opp2,opp3  # a race of three OVs
     Raw sensors published outside the cars' namespaces (a driver not started in /<car>) go in `extra`. -->
<launch>
  <arg name="prefix" default="kmdkl_race"
       doc="bag name prefix; the recording is PREFIX_YYYY-MM-DD-HH-MM-SS.bag (relative to ROS_HOME or absolute)"/>
  <arg name="bag" default="" doc="exact bag path without .bag instead of the timestamped name (overwrites)"/>
  <arg name="ego" default="ego"/>
  <arg name="opp" default="opp"/>
  <arg name="opponents" default="$(arg opp)"
       doc="the OVs' names, comma separated (e.g. opp,opp2,opp3): each one's namespace is recorded too"/>
  <arg name="lz4" default="false" doc="compress the chunks with lz4 (both bag readers handle it)"/>
  <arg name="split_size" default="0" doc="MB: start a new bag file at this size (0: one file)"/>
  <arg name="split_duration" default="" doc="e.g. 300 or 5m: start a new bag file after this long (empty: never)"/>
  <arg name="extra" default="" doc="more topics (regular expressions), space separated, e.g. /imu/data /vesc/sensors/core"/>

  <arg name="_name" value="$(eval ('-O ' + str(arg('bag'))) if str(arg('bag')) else ('-o ' + str(arg('prefix'))))"/>
  <arg name="_split" value="$(eval ('--split --size=%d' % int(arg('split_size'))) if int(arg('split_size')) > 0 else (('--split --duration=' + str(arg('split_duration'))) if str(arg('split_duration')) else ''))"/>
  <arg name="_lz4" value="$(eval '--lz4' if arg('lz4') else '')"/>
  <arg name="_cars" value="$(eval (str(arg('ego')) + ',' + str(arg('opponents')).strip(', ')).replace(' ', '').replace(',', '|'))"/>
  <node pkg="rosbag" type="record" name="record" output="screen"
        args="$(arg _name) $(arg _split) $(arg _lz4) -x '.*_markers?'
              -e '/($(arg _cars))/.*' /tf /tf_static /diagnostics /diagnostics_agg /rosout
              '/sim/.*' $(arg extra)"/>
</launch>
