"""The race session: one steppable race (`race.RaceSession`) that owns the world, each car's senses
(`senses`: estimation, exchange, actuation of the simulation profile, `profiles`) and each car's
control loop (`control_loop`, the loop mpcc_node runs), and the race's definition (`config`), result
(`result`, `scores`) and picture (`plot`); `opponent_predictions` is the EV's prediction of every
other car as predictor_node makes it. Used by the applications and by the ROS nodes that simulate or
drive a car. May import the rooms, `ros` (its ROS-free settings readers) and below;
never `apps`. The submodules are imported by name: `profiles` and `control_loop` load no estimator.
"""
