# Defaults of the balance controller node: the one source of truth (units and ranges are in
# the node's parameter descriptors; docs/controller.md gives the sources).
/**:
  ros__parameters:
    mode: electric               # "electric", "hybrid" (pedals drive, k4 unused) or "manual" (no motor torque)
    k1: 340.0                    # current per tilt [A/rad]
    k2: 0.0                      # current per tilt cubed [A/rad^3]
    k3: 40.0                     # current per tilt rate [A·s/rad]
    k4: 0.0                      # current per wheel rate [A·s/rad] (paper: 0, future work)
    torque_constant: 2.0         # k, wheel torque per motor current [N·m/A]
    max_current: 75.0            # motor current limit [A]
    max_torque: 150.0            # wheel torque limit [N·m]
    max_torque_rate: 3000.0      # torque slew limit [N·m/s]
    start_tilt_limit: 0.15       # power-up and engagement only within this tilt [rad]
    fall_tilt_limit: 0.60        # beyond this tilt: fall, torque off [rad]
    speed_limit: 5.6             # push-back above this speed (Segway i2, 12.5 mph) [m/s]
    speed_hysteresis: 0.2        # push-back ends below speed_limit minus this [m/s]
    pushback_gain: 60.0          # push-back torque per m/s over the limit [N·m/(m/s)]
    pushback_max_torque: 40.0    # push-back torque bound [N·m]
    estimate_timeout: 0.5        # an estimate older than this (wall time) is stale -> SAFE_STOP [s]
    safe_ramp_time: 0.5          # SAFE_STOP ramps the torque to 0 over this sim time [s]
    auto_power_on: true          # press the power switch at the first estimate
    mat_default: true            # mat state until a mat_pressed message arrives (the paper's weights on the mat)
    wheel_radius: 0.2413         # as the plant's wheel_radius, for the speed [m]
    encoder_wait: 0.5            # wall time an estimate waits for the encoder sample of its stamp (lockstep determinism under load) [s]
    run_end: 0.0                 # sim time of the run's last state; scripts/graph.py sets the plant's duration, 0 = not known [s]
    command_token: 0             # WheelTorque.token, as the plant's command_token; scripts/graph.py draws one per run [-]
    wait_readers: ""             # "wheel_torque:N,controller_status:M" matched before subscribing to tilt
