# Defaults of the plant node: the one source of truth (the node declares these names with
# units and ranges; docs/parameters.md derives every number the paper does not give).
/**:
  ros__parameters:
    model: full                  # "full" (wheel, frame, rider bar) or "simplified" (wheel + pendulum)
    mode: lockstep               # "lockstep" (waits for the torque of each period) or "realtime"
    physics_rate: 1000.0         # RK4 steps per second [Hz]
    control_rate: 100.0          # ZOH input periods per second, state/clock publish rate [Hz]
    duration: 0.0                # simulated time after which the node exits, 0 = run until stopped [s]
    rider: A                     # Table 1 subject A-G
    seat_stiffness_ratio: 1.5    # passive seat-joint stiffness / (m3 g l_C3) [-]
    seat_damping_ratio: 0.35     # passive seat-joint damping / (m3 g l_C3) [s]
    wheel_radius: 0.2413         # r [m]
    wheel_mass: 10.0             # m1, both wheels [kg]
    wheel_inertia: 0.50          # I1 about the axle [kg·m^2]
    frame_mass: 48.0             # m2 [kg]
    frame_com_height: 0.20       # l_bike [m]
    frame_inertia: 3.6           # I2 about the frame COM [kg·m^2]
    seat_height: 0.55            # l_seat-axle [m]
    terrain: flat                # "flat" or "bump"
    bump_height: 0.05            # [m]
    bump_length: 1.20            # foot to foot [m]
    bump_start: 1.50             # abscissa of the first foot [m]
    initial_pitch: 0.0873        # frame pitch at t = 0 (5 deg) [rad]
    initial_rider_angle: 0.0     # rider angle relative to the frame at t = 0 [rad]
    initial_speed: 0.0           # wheel-centre speed at t = 0 [m/s]
    max_wheel_torque: 400.0      # commands beyond this magnitude are rejected [N·m]
    max_rider_torque: 400.0      # rider torques beyond this magnitude are rejected [N·m]
    input_timeout: 0.5           # realtime: a torque older than this is dropped to 0 [s]
    torque_timing: hold          # realtime: "hold" (a period runs on the torque held at its tick) or "arrival" (each torque from the physics step after it arrived)
    rider_timeout: 0.5           # a rider torque older than this (sim time) falls back to 0 [s]
    resend_period: 0.2           # lockstep: republish the waiting state after this wall time [s]
    frame_id: world
    start_subscribers: 0         # matched `state` subscriptions to wait for before publishing t = 0 [count]
    start_timeout: 60.0          # exit with an error if they have not all matched after this wall time [s]
    record_csv: ""               # CSV with one row per state (t, x, pitch, torque, ...), "" = none
    rider_model: passive         # built-in rider: "passive" (seat joint only) or "postural" (delayed PD + manoeuvres)
    rider_stiffness_ratio: 1.3   # postural K / (m3 g l_C3), Peterka 2002: 1.2-1.5 [-]
    rider_damping_ratio: 0.35    # postural B / (m3 g l_C3), Peterka 2002: 0.3-0.4 [s]
    rider_delay: 0.15            # neural delay, Peterka 2002: 0.1-0.2 [s]
    rider_speed_gain: 0.2        # lean reference per speed error [rad/(m/s)]
    rider_max_lean: 0.12         # [rad]
    rider_schedule: "0:0"        # speed set-points "t:v, t:v, ..." [s:m/s]
    rider_stop_time: -1.0        # rapid stop start, < 0 = none [s]
    rider_stop_lean: 0.15        # lean-back reference during the stop [rad]
    rider_stop_hold: 1.0         # [s]
    rider_set_point_time: 0.0    # braced rider: time constant of the voluntary set-point [s]
    rider_stop_set_point_time: 0.0  # braced rider: the same for the rapid stop's lean-back [s]
    external_rider: add          # an external rider_torque "add"s to the built-in rider or "replace"s it
    flow_window: 0               # lockstep: at most this many periods ahead of the recorder's /state writes, 0 = off (graph.py: 500 with --record) [periods]
    wait_for_rider: false        # lockstep: also wait for the rider_torque stamped t_k of each period
    rider_sources: ""            # RiderTorque sources accepted (fnmatch patterns, comma-separated), "" = none
    command_token: 0             # WheelTorque.token obeyed; scripts/graph.py draws a random one per run [-]
    fall_angle: 0.8              # |frame or rider pitch| beyond this ends the run: fell (docs/verdicts.md) [rad]
    stall_timeout: 2.0           # lockstep: no accepted torque for this wall time ends the run: stalled [s]
    result_json: ""              # verdict, command counts and deadlines written here at exit, "" = none
    wait_readers: ""             # "/clock:N,diagnostics:M" matched (writer side) before t = 0 is published
