# Settings of the ROS nodes (the algorithms' own numbers live in their config files:
# predictor.yaml, mpcc_*.yaml, estimator.yaml, sim_node.yaml). Each node reads its section;
# a private parameter of the same name (set by a launch file or rosparam) overrides a value.
predictor_node:
  predictor: kmdkl        # the ego's opponent predictor at start (dynamic_reconfigure switches it)
  model_dir: ""           # model directory of that predictor ("": config/predictor.yaml's)
  calibration: ""         # online | offline | none ("": config/predictor.yaml's; dynamic_reconfigure switches it)
  rate: 10.0              # Hz
  state_timeout: 0.3      # s: an older own or opponent state makes the prediction a CAV fallback
  lost_after: 1.0         # s: an older input stops the predictions (the OV is gone)
  prediction_radius: 6.0  # m along the track: with several opponents only those this near (ahead or behind)
                          # are predicted, and the EV's MPCC plans against only those (one opponent: everywhere)
  frame_id: map
  threads: 1              # torch's intra-op threads: the node shares the cores with the car's other
                          # nodes, and a prediction is small (0: torch's default, one per core)
  realtime_priority: 10   # SCHED_FIFO priority of the node's threads, 0: normal scheduling. Rate-monotonic:
                          # estimator 30 (100 Hz) > MPCC 20 (20 Hz) > predictor 10 (10 Hz); the simulator and
                          # the tools stay at normal priority (kmdkl_racing.realtime; needs root or an rtprio limit)
  inputs:                 # who may publish each input and how fast (docs/network-safety.md; kmdkl_racing.ros.input_guard):
                          # publishers: node names, relative to the car's namespace (estimator: /ego/estimator),
                          # absolute, /{other}/... for the other car, or "*" for anyone; a message from anyone
                          # else is dropped and named in the diagnostics (ERROR). max_rate: Hz per publisher
                          # (a token bucket of 0.25 s); faster messages are dropped (WARN naming the topic)
    state: {publishers: [estimator], max_rate: 250.0}                # 100 Hz
    opponent_state: {publishers: [state_exchange], max_rate: 250.0}  # the other car's 100 Hz state, checked
    plan: {publishers: [mpcc], max_rate: 50.0}                       # 20 Hz
    opponent_plan: {publishers: ["/{other}/mpcc"], max_rate: 50.0}   # the OV's own plan (nmpc only)
mpcc_node:
  role: ego               # ego | opponent
  policy: aggressive      # the opponent's policy: a shipped name or a policy file (dynamic_reconfigure switches it)
  switch: ""              # the opponent's policy switches: "POLICY@SECONDS[+close],..." (s after its first control
                          # period with its own state, as a headless race's race --switch counts from the start;
                          # +close: from then on at the first period with another car 0-4 m behind it); "": none
  config: ""              # MPCC YAML ("": mpcc_ego.yaml, or the opponent's policy file)
  backend: ""             # solver back end: sqp | ipopt | fatrop, each with its own limits ("": the MPCC YAML's)
  max_wall_time: 0.0      # s, solver time cap (0: the MPCC YAML's); raise it when simulated time runs slower
  rate: 20.0              # Hz
  state_timeout: 0.25     # s: an older own state commands a safe stop
  safe_stop_force: 2.0    # N of braking during a safe stop
  frame_id: map
  sim_profile: ""         # in simulation, config/sim.yaml's profile: with its `driver` part the opponent's
                          # policy parameters are drawn from driver_seed (as a headless race of that seed draws them)
  driver_seed: 0
  opponent_index: 0       # the opponent's number among the OVs (0: the first, ov; 1: ov2, ...): with several OVs
                          # each draws its own driver from driver_seed, as the headless race's OV of that number
  realtime_priority: 20   # SCHED_FIFO priority (0: normal scheduling; see predictor_node)
  degraded:               # when an input is missing or wrong, solves fail or overrun (kmdkl_racing.control.degraded)
    prediction_timeout: 0.25  # s: an older opponent prediction (the OV: the EV's plan) is not used as is
    state_timeout: 0.2        # s: an older opponent state does not make the CAV stand-in
    max_future: 0.05          # s: an input stamped further ahead of this clock is refused (clock skew)
    jump_speed: 5.0           # m/s: a prediction that moved faster than this ...
    jump_margin: 0.3          # m    ... plus this is refused as a jump
    cav_sigma: 0.1            # m: position sigma of the stand-in at its first step (CAV's circle)
    cav_growth: 0.2           # m/s: its growth along the horizon (0.34 m at 1.2 s)
    growth: 0.5               # m/s: a ghost's sigma grows with the age of the input ...
    max_sigma: 1.0            # m    ... up to this
    clearance: 0.6            # m: a ghost's k sigma stays this far inside the distance to this car
    error_after: 1.0          # s without a usable opponent input: ERROR (WARN before)
    stop_after: 2.0           # s without a usable opponent input: brake to a stop
    near_distance: 3.0        # m ahead along the track where a degraded obstacle lowers the speed limit ...
    near_speed: 1.2           # m/s ... to this (also before the first opponent input)
    failure_run: 5            # failed solves in a row (0.25 s at 20 Hz) that become a safe stop ...
    recover_after: 5          # ... until this many good ones in a row
    overrun_window: 20        # control cycles (1 s at 20 Hz) over which overruns are counted
    overrun_share: 0.1        # share of late cycles tolerated before the speed limit falls ...
    overrun_speed_factor: 0.4 # ... linearly to this factor when every cycle is late
    late_input: 0.1           # s: an own state older than this at the solve makes the cycle late
    crawl_speed: 0.4          # m/s: a planned stop brakes with the MPCC to this, then the safe stop holds
  inputs:                 # see predictor_node
    state: {publishers: [estimator], max_rate: 250.0}
    opponent_prediction: {publishers: [predictor], max_rate: 25.0}   # the ego's: 10 Hz
    opponent_plan: {publishers: ["/{other}/mpcc"], max_rate: 50.0}   # the opponent's: the EV's 20 Hz plan
    opponent_state: {publishers: [state_exchange], max_rate: 250.0}
state_exchange:
  max_age: 0.25           # s, oldest acceptable stamp on arrival
  max_future: 0.05        # s, clock skew tolerated
  stale_after: 0.3        # s without an accepted state: the other car is stale
  max_speed: 5.0          # m/s, faster than any 1/10 car: a bigger jump is impossible
  jump_margin: 0.1        # m, added to max_speed x elapsed
  check_rate: 50.0        # Hz of the staleness check
  sim_profile: ""         # in simulation, config/sim.yaml's profile: with its `exchange` part each received state
                          # is delayed by a drawn latency or dropped, as in the headless race (from link_seed)
  link_seed: 0
  inputs:                 # see predictor_node
    state: {publishers: ["/{other}/estimator"], max_rate: 250.0}     # the other car's 100 Hz state
estimator_node:
  rate: 100.0             # Hz of odom and state
  frame_id: map
  publish_tf: true        # <car>/odom -> <car>/base_link with each estimate, map -> <car>/odom fixed (identity)
  realtime_priority: 30   # SCHED_FIFO priority (0: normal scheduling; see predictor_node)
  inputs:                 # the sensors (see predictor_node): no launch file names the car's drivers, so anyone
                          # may publish them ("*": name the drivers in the car's nodes.yaml); in simulation
                          # ego/opponent.launch admit /sim only. max_rate: 2.5 x config/sensors.yaml's rates
    pose: {publishers: ["*"], max_rate: 100.0}
    imu: {publishers: ["*"], max_rate: 250.0}
    wheel: {publishers: ["*"], max_rate: 125.0}
ackermann_adapter:
  rate: 50.0              # Hz of drive commands
  timeout: 0.2            # s without a VehicleCommand: speed 0
race_monitor:
  laps: 1
  time_limit: 60.0        # s of simulated racing
  startup_timeout: 600.0  # s of wall time for both MPCCs to start
  stop_on_major: true
  until_overtakes: 0      # end the race once the EV has completed this many overtakes (0: race the laps; make demo: 1)
track_publisher:
  frame_id: map
lap_timer:
  frame_id: map
  marker_rate: 5.0        # Hz of the rviz text
