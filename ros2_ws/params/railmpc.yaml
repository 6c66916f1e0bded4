# railmpc node parameters (ros__parameters), read by every way of starting the graph:
#   ros2 run <pkg> <exe> --ros-args --params-file ros2_ws/params/railmpc.yaml   (ROS 2 install)
#   ros2 launch ros2_ws/launch/railmpc.launch.py                              (ROS 2 install)
#   railmpc up ...                  (this machine; it overrides mode/duration/seed/controller/... per run)
# Generated from the nodes' declarations by `python -m railmpc_bringup.params_yaml`; a test checks that
# they match. SI units. read-only = fixed at start; the others may be changed at run time within their
# ranges (ros2 param set); a change out of range is refused with a reason and the old value kept.

track:
  ros__parameters:
    vehicle_params: ""  # vehicle parameter YAML (empty: the core's shipped set). read-only.
    track: "random"  # track spec: random | gradient | dip | crest | csv:FILE | replay:RUN.mcap. read-only.
    duration: 0.0  # run length, s (0: follow the sim's; else it must agree) [0.0, 100000.0]. read-only.
    seed: 1  # random track seed (numpy PCG64) [0, 2147483647]. read-only.
    lookahead: 32  # samples published ahead of the sim's step [1, 32]. read-only.
    realtime_priority: 0  # realtime: SCHED_FIFO priority of the process's threads (0: normal); a spin_in_thread executor thread (parameters, /diagnostics of the sim and the controller) stays on normal scheduling [0, 99]. read-only.
    diagnostics_period: 1.0  # period of /diagnostics, s [0.05, 60.0]. read-only.
    min_track_subscribers: 1  # the first sample waits until the track topic has this many matched subscribers (2: sim and recorder) [0, 100]. read-only.

sim:
  ros__parameters:
    vehicle_params: ""  # vehicle parameter YAML (empty: the core's shipped set). read-only.
    mode: "lockstep"  # lockstep (deterministic) or realtime (1 kHz wall clock). read-only.
    force_source: "command"  # the force applied to the vehicle: command (/railmpc/actuator, an ideal actuator) or measured (/railmpc/actuator/measured, what the actuators applied). read-only.
    duration: 2.0  # run length, s (the track node follows it) [0.001, 100000.0]. read-only.
    command_timeout: 0.01  # realtime: zero force when the newest command is older than this (counted from the measurement it answers; an on-time command is one period old when applied), s (run time: lower only) [0.002, 1.0].
    track_hold: 100  # realtime: a missing track sample is replaced by the last one at most this many samples in a row, then the run stops with a fault [0, 1000]. read-only.
    actuator_max_force: 50000.0  # the actuator's rating: it never applies more, whatever it is commanded, N per actuator [1.0, 1000000.0]. read-only.
    actuator_slew_rate: 20000000.0  # the actuator's own slew-rate limit (zero force is applied at once), N/s [1.0, 1000000000000.0]. read-only.
    lockstep_command_timeout: 30.0  # lockstep: wall time to wait for the command of a step before applying zero force, s (run time: lower only) [0.1, 3600.0].
    track_timeout: 10.0  # lockstep: wall time to wait for a track sample, once the track node has been sending, before the run stops with a fault, s [0.1, 3600.0].
    start_timeout: 30.0  # realtime: wait this long for the graph to connect, s [1.0, 600.0]. read-only.
    realtime_priority: 0  # realtime: SCHED_FIFO priority of the process's threads (0: normal); a spin_in_thread executor thread (parameters, /diagnostics of the sim and the controller) stays on normal scheduling [0, 99]. read-only.
    cpu_latency_us: 0  # CPU wake-up latency requested from the kernel (PM QoS, /dev/cpu_dma_latency) while the node runs, us (-1: leave the idle policy alone) [-1, 1000000]. read-only.
    cpu_affinity: ""  # the CPUs every thread of the process may run on, as taskset -c lists them (e.g. 1 or 0,2-3; empty: all). read-only.
    publish_suspension: true  # publish /railmpc/vehicle/suspension every step. read-only.
    publish_sensors: false  # publish the sensor readings (Imu per accelerometer, deflection JointState) every step. read-only.
    sensors: ""  # sensor set and noise YAML (empty: the core's shipped set). read-only.
    sensor_noise: ""  # noise level of the sensor file: ideal | typical | poor (empty: the file's). read-only.
    sensor_seed: -1  # sensor-noise seed (-1: the file's) [-1, 2147483647]. read-only.
    output_dir: ""  # write sim_run.npz and sim_summary.json here at the end (empty: a new folder sim-<date>-<time> in the working directory). read-only.
    exit_when_done: true  # exit after the last step. read-only.
    diagnostics_period: 1.0  # period of /diagnostics, s [0.05, 60.0]. read-only.
    min_vehicle_subscribers: 1  # step 0 waits until the vehicle topic has this many matched subscribers (2: controller and recorder) [0, 100]. read-only.
    min_sensor_subscribers: 1  # with publish_sensors: step 0 waits until each sensor topic has this many matched subscribers [0, 100]. read-only.
    min_suspension_subscribers: 0  # step 0 waits until the suspension topic has this many matched subscribers (1 with a recorder) [0, 100]. read-only.

controller:
  ros__parameters:
    vehicle_params: ""  # vehicle parameter YAML (empty: the core's shipped set). read-only.
    controller: "skyhook"  # controller: passive | skyhook | mpc. read-only.
    mode: "lockstep"  # lockstep or realtime (the MPC solves out of process in realtime). read-only.
    skyhook_gain: 80000.0  # skyhook damping per end, N s/m [0.0, 10000000.0]. read-only.
    skyhook_corner_hz: 0.1  # practical skyhook corner, Hz (0: ideal) [0.0, 100.0]. read-only.
    state_source: "full"  # full: the state from /railmpc/vehicle; estimated: a Kalman filter on the sensor topics only. read-only.
    delay_model: "line"  # estimated: the filter's trailing input, line (delay line) or white. read-only.
    sensors: ""  # sensor set and noise YAML (empty: the core's shipped set). read-only.
    sensor_noise: ""  # noise level of the sensor file: ideal | typical | poor (empty: the file's). read-only.
    sensor_seed: -1  # sensor-noise seed (-1: the file's) [-1, 2147483647]. read-only.
    driver: "topic"  # actuator driver (entry point in railmpc.actuator_drivers). read-only.
    max_force: 50000.0  # force clamp per actuator, N (run time: lower only) [1.0, 1000000.0].
    max_slew_rate: 20000000.0  # force slew-rate limit, N/s (run time: lower only) [1.0, 1000000000000.0].
    watchdog_timeout: 0.01  # zero force after this long without a command, s (run time: lower only) [0.001, 1.0].
    estop_release_file: ""  # the e-stop is released (~/reset_estop) only when the operator has written this file on this machine after the stop, owned by the node's user and writable by no one else (empty: only a restart releases it). read-only.
    realtime_priority: 0  # realtime: SCHED_FIFO priority of the process's threads (0: normal); a spin_in_thread executor thread (parameters, /diagnostics of the sim and the controller) stays on normal scheduling [0, 99]. read-only.
    cpu_latency_us: 0  # CPU wake-up latency requested from the kernel (PM QoS, /dev/cpu_dma_latency) while the node runs, us (-1: leave the idle policy alone) [-1, 1000000]. read-only.
    cpu_affinity: ""  # the CPUs every thread of the process may run on, as taskset -c lists them (e.g. 1 or 0,2-3; empty: all). read-only.
    diagnostics_period: 1.0  # period of /diagnostics, s [0.05, 60.0]. read-only.
    mpc_gamma2: 1000.0  # LMI-MPC H-infinity level gamma^2 [1e-06, 1000000000000.0]. read-only.
    mpc_q1: 44.44444444444444  # weight on body accelerations, (m/s^2)^-2 [0.0, 1000000000000.0]. read-only.
    mpc_q2: 2500.0  # weight on secondary deflections, m^-2 [0.0, 1000000000000.0]. read-only.
    mpc_r1: 1.0e-08  # weight on actuator forces, N^-2 [0.0, 1000000.0]. read-only.
    mpc_wbar: 0.5  # disturbance bound ||w||_2, m/s [1e-09, 1000.0]. read-only.
    mpc_u_max: 0.0  # force constraint per actuator, N (0: off) [0.0, 10000000.0]. read-only.
    mpc_defl_max: 0.0  # secondary deflection constraint, m (0: off) [0.0, 1.0]. read-only.
    mpc_backend: "ipm"  # SDP backend: those that pass the accuracy tests (railmpc_core.lmi.config.BACKENDS). read-only.
    mpc_actuator_aware: ""  # the unconstrained MPC gain designed for these actuators: a first-order lag spec, lag:FC_HZ (as railmpc simulate --mpc-actuator-aware --actuator; empty: off). read-only.
    mpc_max_gain_age: 10000  # realtime: SDP gains solved for older states leave the certified bank (samples) [1, 100000]. read-only.
    mpc_inloop_budget: 0  # realtime: IPM iterations at x[k] inside the cycle, applied where certified (0: off) [0, 50]. read-only.
    mpc_inloop_phase: "before"  # realtime: the in-loop iterations before the command (their gain applied at x[k]) or after it (applied from the next sample where certified there). read-only.
    mpc_solver_process: true  # realtime: the SDPs in a process of their own (false: none; the bank then holds the rest gain and the in-loop gains of mpc_inloop_phase after). read-only.
    mpc_solver_budget: 0  # realtime: IPM iterations per state in the solver process, from the last state's iterate (0: full solves) [0, 50]. read-only.
    mpc_solver_priority: 0  # realtime: SCHED_FIFO priority of the solver process, below realtime_priority (0: normal scheduling) [0, 98]. read-only.
    mpc_prediction_horizon: 0  # realtime: the solver process solves for the state predicted this many samples ahead (0: for x[k]) [0, 50]. read-only.
    can_interface: "virtual"  # python-can interface (socketcan, virtual, pcan, ...). read-only.
    can_channel: "railmpc"  # CAN channel (e.g. can0). read-only.
    can_bitrate: 500000  # CAN bit rate, bit/s [10000, 8000000]. read-only.
    can_base_id: 512  # command frame ID (status = +1), 11-bit [0, 2046]. read-only.
    can_status_timeout: 0.05  # fault when no status frame for this long, s [0.001, 10.0].
