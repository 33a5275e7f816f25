# Tilt estimate of one IMU (frame or rider), from the tilt estimator.
# Pitch about +y (REP-103, leaning forward positive).

std_msgs/Header header

float64 theta                   # tilt angle [rad]
float64 theta_rate              # bias-corrected tilt rate [rad/s]
float64 gyro_bias               # estimated gyro bias about +y [rad/s]
float64 theta_variance          # propagated variance of theta [rad^2]
float64 theta_rate_variance     # variance of theta_rate [(rad/s)^2]
float64 gyro_bias_variance      # variance of gyro_bias [(rad/s)^2]

string[] state_names            # names of the filter state, e.g. ["theta", "gyro_bias"]
float64[] covariance            # full state covariance, row-major, len = n^2 [SI units of the states squared]

float64 innovation              # last accelerometer-tilt innovation [rad]; NaN if no update
float64 nis                     # normalised innovation squared of that update [-]; NaN if no update
float64 accel_norm_error        # | |a| - g | of the last sample [m/s^2]
bool accel_update_used          # false when the accelerometer update was gated out
uint32 gated_count              # accelerometer updates gated out since start
uint32 dropped_count            # input samples dropped as malformed since start

string filter_name              # "kalman" or "complementary"
