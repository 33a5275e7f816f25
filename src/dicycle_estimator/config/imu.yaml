# Defaults of one simulated IMU node (frame instance; the graph's YAML overrides for the rider).
/**:
  ros__parameters:
    mount: frame                   # "frame" or "rider"
    mount_distance: 0.30           # frame: above the axle; rider: above the seat hinge [m]
    seat_height: 0.55              # as the plant's seat_height [m]
    seat_angle: 0.0                # as the plant's seat_angle [rad]
    seed: 1                        # noise seed
    frame_id: ""                   # "" = "<mount>_imu"
    publish_encoder: true          # also publish wheel_encoder (sensor_msgs/JointState)
    wait_readers: ""               # "imu/data_raw:N,wheel_encoder:M" matched before subscribing to state
