# State machine of the balance controller (Segway operating rules, paper 3.2.1).

uint8 STATE_OFF = 0             # power off, no torque
uint8 STATE_STANDBY = 1         # powered, waiting for tilt within the start limit and rider present
uint8 STATE_BALANCING = 2       # balance law active
uint8 STATE_PUSHBACK = 3        # balancing, above the speed limit: extra torque tilts the vehicle back
uint8 STATE_SAFE_STOP = 4       # stale/missing/invalid estimate: torque ramps to zero
uint8 STATE_FALLEN = 5          # tilt beyond the fall limit: torque off

std_msgs/Header header

uint8 state
string state_name
string reason                   # why the last transition happened
string mode                     # "electric", "hybrid" or "manual"

bool rider_present              # mat pressure sensor pressed
float64 estimate_age            # age of the newest tilt estimate [s]
float64 wheel_speed             # vehicle speed used for push-back [m/s]
float64 motor_power             # electrical-mechanical motor power tau*omega, negative when regenerating [W]
float64 pedal_power             # rider pedal power [W]
float64 regenerated_energy      # energy returned by the motor since start [J]
