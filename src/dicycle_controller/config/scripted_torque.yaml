# Defaults of the scripted_torque node (a ground-truth driver, not the balance controller).
/**:
  ros__parameters:
    profile: balance        # "balance" (paper law on ground-truth pitch), "zero", "constant", "sine"
    k1: 340.0               # [A/rad]
    k2: 0.0                 # [A/rad^3]
    k3: 40.0                # [A·s/rad]
    k4: 0.0                 # [A·s/rad]
    torque_constant: 2.0    # k [N·m/A]
    max_current: 75.0       # [A]
    max_torque: 150.0       # [N·m]
    amplitude: 0.0          # constant torque or sine amplitude [N·m]
    frequency: 1.0          # sine frequency [Hz]
    record_csv: ""          # if set, every received state is written to this CSV file
    command_token: 0        # WheelTorque.token, as the plant's command_token [-]
