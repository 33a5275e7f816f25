# Resonance analysis of the loop that runs, linearised at upright, flat ground, at rest
# (dicycle_analysis.closed_loop): the plant's own model (full, with the seat joint and the
# postural rider's delay as a Pade approximant, or simplified) closed by all of the controller's
# gains in its mode, with the gains, subject and rider of the run (its recorded parameters).
# The paper's k4 = 0 bounds (eqs 29-30, printed and corrected) are given beside.

std_msgs/Header header

string model                    # plant model of the run: "full" or "simplified"
string rider                    # the rider in the loop, e.g. "postural (K = ..., d = 0.15 s, Pade 4)"
string parameters_source        # where the run's parameters came from: "launcher" or "bag (player)"
float64 theta_dot0              # tilting rate used for the paper's bounds below [rad/s]
float64 k1_prime                # k * k1, torque per tilt [N·m/rad]
float64 k3_prime                # k * k3, torque per tilt rate [N·m·s/rad]
float64 k4_prime                # k * k4, torque per wheel rate [N·m·s/rad] (0 in hybrid mode)

bool stable                     # every closed-loop pole in the open left half plane
bool marginal                   # none in the right half plane, one at 0 (no wheel-speed feedback)
float64[] pole_real             # closed-loop poles, real parts [1/s]
float64[] pole_imag             # closed-loop poles, imaginary parts [rad/s]
float64 natural_frequency       # undamped natural frequency |lambda|/2pi of the swing mode [Hz]
float64 damping_ratio           # damping ratio -Re/|lambda| of the swing mode [-]
float64 damped_frequency        # damped frequency |Im|/2pi of the swing mode: what a rider sees swing [Hz]
bool resonant                   # |theta/tau_human| has a peak (stable or marginal loop)
float64 resonant_frequency      # frequency of the peak of |theta/tau_human| [Hz]; NaN if none
float64 resonant_peak_gain      # |theta/tau_human| at that frequency [rad/(N·m)]

float64 k1_bound_printed        # the paper's bound on k1' (eq 29) as printed [N·m/rad]
float64 k1_bound_corrected      # the derived bound on k1' (k4 = 0) [N·m/rad]
float64 k3_bound_printed        # the paper's bound on k3' (eq 30) as printed [N·m·s/rad]
float64 k3_bound_corrected      # the derived bound on k3' (k4 = 0) [N·m·s/rad]
float64 k1_margin               # k1' - k1_bound_corrected [N·m/rad]
float64 k3_margin               # k3' - k3_bound_corrected [N·m·s/rad]

string source                   # "parameters" (the run's) and the swing topic the window came from
