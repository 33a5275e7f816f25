# Torques the rider applies, from a rider model or any external rider-input publisher.
# Sign (REP-103, y left): positive tau_human pitches the rider's upper body forward about +y at
# the seat hinge; the equal and opposite reaction acts on the dicycle frame (full model).
# In the simplified one-body model the paper's tau_human acts between the wheel pair and the
# rider+frame body, opposite to tau_wheel (eqs 17-18); see docs/derivation.md.

std_msgs/Header header

float64 torque          # tau_human: rider moment about the seat hinge [N·m]
float64 pedal_torque    # torque the rider's pedalling puts on the wheel pair about +y (hybrid/manual modes) [N·m]

string source           # who produced it, e.g. "rider_model", "profile:sine", "csv:myfile.csv"
string label            # manoeuvre or phase label, e.g. "lean_forward", "postural", "stop"
