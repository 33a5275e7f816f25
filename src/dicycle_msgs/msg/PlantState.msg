# Ground-truth state of the simulated dicycle, published by the plant once per control period.
# World frame: x forward along the track, z up (REP-103); pitch angles are positive about +y
# (top of the body leaning forward). Everything needed to compute the specific force at any
# point of the frame or the rider: wheel-centre acceleration, frame and rider angles, rates and
# angular accelerations (the geometry lives in the plant parameters).

std_msgs/Header header

string model                    # "full" (wheel, frame, rider bar) or "simplified" (wheel + one pendulum)

# Wheel pair
float64 x                       # wheel-centre position along the track [m]
float64 x_dot                   # wheel-centre horizontal velocity [m/s]
float64 x_ddot                  # wheel-centre horizontal acceleration [m/s^2]
float64 z                       # wheel-centre height above the flat datum [m]
float64 z_dot                   # wheel-centre vertical velocity [m/s]
float64 z_ddot                  # wheel-centre vertical acceleration [m/s^2]
float64 phi                     # wheel rotation angle about +y, absolute [rad]
float64 phi_dot                 # wheel angular rate [rad/s]
float64 phi_ddot                # wheel angular acceleration [rad/s^2]

# Dicycle frame (the simplified model's pendulum: rider and frame as one body)
float64 pitch                   # frame pitch from its upright reference (paper psi') [rad]
float64 pitch_rate              # [rad/s]
float64 pitch_accel             # [rad/s^2]

# Rider bar hinged at the seat (full model; zeros in the simplified model)
float64 rider_angle             # rider angle relative to the frame (paper Theta) [rad]
float64 rider_angle_rate        # [rad/s]
float64 rider_angle_accel       # [rad/s^2]
float64 rider_pitch             # rider absolute pitch = pitch + rider_angle [rad]

# Terrain under the wheel
float64 contact_x               # horizontal position of the wheel-ground contact point [m]
float64 ground_height           # ground height at the contact point [m]
float64 ground_slope            # ground slope angle at the contact point, positive uphill [rad]

# Inputs held over the period that ended at this stamp, and bookkeeping
float64 wheel_torque            # tau_wheel applied (after rejection of bad commands) [N·m]
float64 rider_torque            # tau_human applied [N·m]
float64 pedal_torque            # rider pedal torque applied [N·m]
float64 energy                  # total mechanical energy T + V (datum: wheel centre on flat ground) [J]
uint64 step                     # physics steps integrated since start
