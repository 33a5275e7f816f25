# Defaults of the balance controller node: the one source of truth (units and ranges are in
# the node's parameter descriptors; docs/controller.md gives the sources).
/**:
  ros__parameters:
    mode: electric               # "electric", "hybrid" (pedals set the tracked speed) or "manual" (no motor torque)
    live_tuning: true            # accept live changes of the gains and rules (each one audited); false: refuse every change
    k1: 340.0                    # current per tilt [A/rad]
    k2: 0.0                      # current per tilt cubed [A/rad^3]
    k3: 40.0                     # current per tilt rate [A·s/rad]
    k4: 0.0                      # current per wheel rate [A·s/rad] (paper: 0, future work)
    torque_constant: 2.0         # k, wheel torque per motor current [N·m/A]
    max_current: 75.0            # motor current limit [A]
    max_torque: 150.0            # wheel torque limit [N·m]
    max_torque_rate: 3000.0      # torque slew limit [N·m/s]
    start_tilt_limit: 0.15       # power-up and engagement only within this tilt [rad]
    fall_tilt_limit: 0.35        # beyond this tilt: the pitch limit, torque off (Segway: about 20 deg) [rad]
    speed_limit: 5.6             # push-back above this speed (Segway i2, 12.5 mph) [m/s]
    speed_hysteresis: 0.2        # push-back ends below speed_limit minus this [m/s]
    pushback_gain: 60.0          # push-back torque per m/s over the limit [N·m/(m/s)]
    pushback_max_torque: 40.0    # push-back torque bound [N·m]
    estimate_timeout: 0.5        # an estimate older than this (wall time) is stale -> SAFE_STOP [s]
    safe_ramp_time: 0.5          # SAFE_STOP ramps the torque to 0 over this sim time [s]
    beginner: false              # beginner mode: speed limit beginner_speed_limit
    beginner_speed_limit: 2.68224  # Segway beginner key, 6 mph [m/s]
    reduced_speed_limit: 2.68224   # speed limit in REDUCED (reduced performance), as the beginner key [m/s]
    mat_sensor_count: 4          # rider-detect sensors under the mat (paper 3.2.1) [-]
    full_speed_sensors: 3        # fewer loaded (one or more): REDUCED (Segway) [-]
    stop_deceleration: 1.0       # STOPPING ramps the speed reference to 0 at this rate [m/s^2]
    stop_window: 10.0            # STOPPING lasts at least this before STANDBY (Segway safety shutdown) [s]
    standstill_speed: 0.1        # below this, the reference at 0, the vehicle stands [m/s]
    soc_low: 0.10                # battery at or below this: REDUCED [-]
    soc_full: 0.98               # battery at or above this, no room to regenerate: REDUCED [-]
    soc_empty: 0.02              # battery at or below this: STOPPING [-]
    speed_gain: 8.0              # current per wheel-rate error where a speed reference is tracked [A·s/rad]
    pedal_mass: 150.0            # hybrid: mass the pedal torque accelerates [kg]
    pedal_drag: 25.0             # hybrid: generator drag on the pedalled speed [N·s/m]
    pedal_brake_gain: 3.0        # hybrid: a braking pedal torque counts this many times [-]
    battery_energy: 2700000.0    # usable battery energy (0.75 kWh) [J]
    initial_soc: 0.8             # battery state of charge at power-up [-]
    stick_shake_reserve: 0.8     # stick shake when |torque| reaches this share of max_torque [-]
    auto_power_on: true          # press the power switch at the first estimate
    mat_default: true            # mat state (all sensors or none) until mat_pressed/mat_load arrives (the paper's weights on the mat)
    wheel_radius: 0.2413         # as the plant's wheel_radius, for the speed [m]
    encoder_wait: 0.5            # wall time an estimate waits for the encoder sample of its stamp (lockstep determinism under load) [s]
    run_end: 0.0                 # sim time of the run's last state; scripts/graph.py sets the plant's duration, 0 = not known [s]
    command_token: 0             # WheelTorque.token, as the plant's command_token; scripts/graph.py draws one per run [-]
    wait_readers: ""             # "wheel_torque:N,controller_status:M" matched before subscribing to tilt
