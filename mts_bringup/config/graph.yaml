# The rig's graph, defined once. mts_bringup.graph reads it; both the launch files
# (ros2 launch mts_bringup sim.launch.py) and the pip-only runner (mts launch sim) build
# their processes from what it returns. Parameters are SI.
namespace: rig

# Launch arguments: name -> default, description. Values are strings, as on a command line.
# $(config_dir) in a parameter is the directory of this file.
arguments:
  backend: {default: sim, description: "device backends: sim (the simulated plant) or hw (Linux sysfs/GPIO on the rig)"}
  use_sim_time: {default: "false", description: "all nodes on /clock (true in lockstep)"}
  lockstep: {default: "false", description: "sim only: the plant advances one period per answered sample, on /clock"}
  compose: {default: auto, description: "true: the nodes of each container below share one process (ROS 2 composition); false: a process per node; auto: true in lockstep"}
  realtime: {default: auto, description: "true: the control loop's processes (and the recorder, lower) run under SCHED_FIFO where the OS permits (else the normal scheduler, with a warning); false: never; auto: true on the rig profile, false otherwise; never in lockstep"}
  controller: {default: fuzzy4, description: "fuzzy2 | fuzzy4 | pi | open_loop | slipmap"}
  normal_force: {default: "0.7", description: "total nip normal force, N: the simulated plant's (sim only) and, on every profile, the force the controller reads its slip map at (slip_map_force: on the rig give the adjuster's setting)"}
  target_speed: {default: "0.06", description: "target sheet speed, m/s"}
  record: {default: "false", description: "start bag_recorder on all topics"}
  live_view: {default: "false", description: "start foxglove_bridge (Foxglove WebSocket live view on port 8765)"}
  bag: {default: "", description: "replay: the bag directory to play; record: output directory (empty = bags/<timestamp>)"}
  sample_period: {default: "0.002", description: "sim only: plant sample and control period, s"}
  sheet_model: {default: rigid, description: "sim only: rigid | flexible"}
  seed: {default: "0", description: "sim only: plant random seed"}
  scenario: {default: constant, description: "sim only: the run's timeline (constant, target_step, sheet_train, force_step, heavy_paper, load_pulse; docs/scenarios.md)"}
  profile: {default: ideal, description: "sim only: ideal (clean physics) or testbed (the paper's rig: its sensing chain, run-out, adjuster, drag; docs/plant.md)"}
  run_dir: {default: "", description: "sim only: the run's own directory, where a tare or span of the simulated load cells writes load_cells.yaml ('' = a temporary directory of the reader; never the user's rig calibration)"}
  plant_file: {default: "", description: "sim only: the plant.yaml the simulated plant loads ('' = the one mts_core ships; docs/plant.md); the arguments above that set plant parameters win over it"}
  estimator: {default: "", description: "the sheet-state method: kalman | counting | fused (the driven roller's encoder fitted to the line edges; docs/estimator.md); '' = the plant profile's own (ideal: kalman, testbed: counting; the rig: kalman)"}

# Which nodes each profile starts, in start order. Stopping goes motor first, then the
# reverse of this order, and the recorder last.
profiles:
  sim: [sim_plant, power_stage, stepper_driver, encoder_reader, load_cell_reader, line_velocity_estimator, slip_monitor, fuzzy_controller]
  rig: [power_stage, stepper_driver, encoder_reader, load_cell_reader, line_velocity_estimator, slip_monitor, fuzzy_controller]
  replay: [bag_player]

# Nodes left out in lockstep. The power-stage supervisor switches the drive off when the
# driver falls silent for 0.15 s of wall time; in lockstep the simulated world advances only
# when the driver answers, so a dead or hung driver stops sim time itself (the plant reports
# a stall), and a wall-clock cut would make a run depend on the machine's load.
not_in_lockstep: [power_stage]

# Nodes added when a boolean launch argument is true.
optional:
  live_view: foxglove_bridge
  record: bag_recorder

# Composition (launch argument compose): each container runs the nodes listed, those of the
# profile, in one process on one executor; Fast DDS delivers between them in-process, with no
# transport and no thread hand-off. A lockstep sample crosses plant, estimator, controller and
# driver in turn, so this is what makes lockstep fast. The recorder and the live view are
# never composed (they take messages in their own way, and the recorder must outlive the rest).
# A container's nodes run one callback at a time, in the order their messages arrive: the
# control loop (plant -> estimator and encoders -> controller -> driver) has a container of its
# own, and the monitors, which no command waits for, run beside it in a second one.
containers:
  rig_container: [sim_plant, stepper_driver, fuzzy_controller, line_velocity_estimator, encoder_reader]
  monitor_container: [slip_monitor, load_cell_reader]
# In lockstep every node shares the one container instead. The plant waits for the loop only,
# so monitors in a process of their own fall behind it on a loaded machine, by seconds of
# simulated time: their outputs then depend on the load (samples overwritten in a full
# history, the backlog cut off when the run stops). On the loop's executor they take each
# sample in turn, and a lockstep run records the same values whatever else the machine does.
lockstep_containers:
  rig_container: [sim_plant, stepper_driver, fuzzy_controller, line_velocity_estimator, encoder_reader, slip_monitor, load_cell_reader]

# Real-time scheduling (launch argument realtime): a node with a `sched_priority` (1-99)
# runs under SCHED_FIFO at that priority; a container takes its nodes' highest. The control
# loop (plant -> estimator and encoders -> controller -> driver) at 40, below the kernel's
# threaded interrupts (50); the recorder at 20, so ordinary processes cannot starve it into
# losing samples and it never delays the loop. Never in lockstep, where the graph runs flat
# out and would starve the machine, and by default (auto) only on the rig: a simulation on a
# desk asks with realtime:=true. The monitors and the live view keep the normal scheduler.

# Per plant profile (launch argument profile): parameters it sets on the nodes. The test-bed
# reads its line sensors as the paper's rig did: lines counted over a window (docs/estimator.md).
plant_profiles:
  ideal: {}
  testbed: {line_velocity_estimator: {method: counting}}

# Launch arguments that set one node parameter when given (not empty), over the plant profile's.
argument_parameters:
  estimator: {line_velocity_estimator: method}

# Controller node -> the estimator node whose sheet/state it reads: the controller's settings
# whose defaults depend on the estimate (run-out and slip-map feed-forward, the driven roller's
# creep, the gain schedule) take those of the estimator's resolved `method`, decided in one
# place (mts_core.control.config.ESTIMATOR_DEFAULTS: on for fused, the paper's otherwise), under
# every parameter the controller is given here, by an argument or by -p / a parameter file.
estimator_defaults:
  fuzzy_controller: line_velocity_estimator

# Per-backend choice of each driver's `backend` parameter.
backends:
  sim: {power_stage: sim, stepper_driver: sim, encoder_reader: sim, load_cell_reader: sim, line_velocity_estimator: sim}
  hw: {power_stage: pwm_sysfs, stepper_driver: pwm_sysfs, encoder_reader: counter_sysfs, load_cell_reader: iio_sysfs, line_velocity_estimator: gpio}

nodes:
  sim_plant:
    package: mts_nodes
    executable: sim_plant
    sched_priority: 40   # control loop: SCHED_FIFO in real time
    respawn: false
    parameters:
      normal_force: $(normal_force)
      sheet_model: $(sheet_model)
      seed: $(seed)
      profile: $(profile)
      scenario: $(scenario)
      sample_period: $(sample_period)
      config_file: $(plant_file)
      lockstep: $(lockstep)
      start_on_request: $(lockstep)   # the runner releases it once the recorder listens
      autofeed: true
  power_stage:
    # the supervisor outside the driver: switches the power stage off within 200 ms when the
    # driver's heartbeat stops or its process dies. Never composed: it must outlive the driver.
    package: mts_nodes
    executable: power_stage
    sched_priority: 46   # above the driver it watches
    respawn: true
    parameters:
      heartbeat_timeout: 0.15
  stepper_driver:
    package: mts_nodes
    executable: stepper_driver
    sched_priority: 45   # above the loop: its command watchdog stops the motor however busy the loop is
    lifecycle: true
    respawn: true
    motor: true          # stopped first on shutdown
    parameters:
      roller_radius: 0.010
      full_steps_per_rev: 200
      microsteps: 16
      command_timeout: 0.1
  encoder_reader:
    package: mts_nodes
    executable: encoder_reader
    sched_priority: 40   # control loop: SCHED_FIFO in real time
    lifecycle: true
    respawn: true
    parameters:
      roller_radius: 0.010
  load_cell_reader:
    package: mts_nodes
    executable: load_cell_reader
    lifecycle: true
    respawn: true
    parameters:
      calibration_dir: $(run_dir)   # sim: tare and span write the run's own calibration here
  line_velocity_estimator:
    package: mts_nodes
    executable: line_velocity_estimator
    sched_priority: 40   # control loop: SCHED_FIFO in real time
    respawn: true
    parameters:
      # measured line positions of the sheet (for the simulated plant: its seed-0 pattern,
      # built by `mts calibrate lut --from-sim --seed 0`)
      lut_file: $(config_dir)/line_lut.csv
  slip_monitor:
    package: mts_nodes
    executable: slip_monitor
    respawn: true
    parameters: {}
  fuzzy_controller:
    package: mts_nodes
    executable: fuzzy_controller
    sched_priority: 40   # control loop: SCHED_FIFO in real time
    respawn: true
    parameters:
      controller: $(controller)
      target_speed: $(target_speed)
      scenario: $(scenario)
      slip_map_force: $(normal_force)   # the slip map is read at the adjuster's setting (sim: the plant's force)
  bag_recorder:
    package: mts_nodes
    executable: bag_recorder
    respawn: false
    recorder: true       # stopped last, so the bag holds the shutdown
    sched_priority: 20   # below the loop, above ordinary processes (real time only)
    parameters:
      output: $(bag)
      all: true
      discovery_period: 0.1   # s: a lockstep run starts once every topic is subscribed
  foxglove_bridge:
    package: mts_nodes
    executable: foxglove_bridge
    respawn: true
    parameters:
      port: 8765
  bag_player:
    package: mts_nodes
    executable: bag_player
    respawn: false
    parameters:
      bag: $(bag)
      clock: true
