# Resonance analysis of the closed loop linearised at theta = 0 (paper 2.5, eqs 23-30).

std_msgs/Header header

float64 theta_dot0              # tilting rate at theta = 0 used in the linearisation [rad/s]
float64 k1_prime                # k' * k1, torque per tilt [N·m/rad]
float64 k3_prime                # k' * k3, torque per tilt rate [N·m·s/rad]

bool stable                     # every closed-loop pole in the open left half plane
float64[] pole_real             # closed-loop poles, real parts [1/s]
float64[] pole_imag             # closed-loop poles, imaginary parts [rad/s]
float64 natural_frequency       # undamped natural frequency of the tilt mode [Hz]
float64 damping_ratio           # damping ratio of the tilt mode [-]
bool resonant                   # a resonant peak exists (damping ratio < 1/sqrt(2))
float64 resonant_frequency      # frequency of the peak of |theta/tau_human| [Hz]; NaN if none
float64 resonant_peak_gain      # |theta/tau_human| at that frequency [rad/(N·m)]

float64 k1_bound_printed        # the paper's bound on k1' (eq 29) as printed [N·m/rad]
float64 k1_bound_corrected      # the derived bound on k1' [N·m/rad]
float64 k3_bound_printed        # the paper's bound on k3' (eq 30) as printed [N·m·s/rad]
float64 k3_bound_corrected      # the derived bound on k3' [N·m·s/rad]
float64 k1_margin               # k1' - k1_bound_corrected [N·m/rad]
float64 k3_margin               # k3' - k3_bound_corrected [N·m·s/rad]

string source                   # "parameters" or the measured swing-frequency topic
