# Motor torque command for the wheel pair, from the balance controller to the plant.
# Sign (REP-103, body x forward, y left, z up): positive torque acts on the wheels about +y,
# i.e. it drives the vehicle forward; the equal and opposite reaction acts on the frame.
# In lockstep runs header.stamp must equal the stamp of the PlantState (or estimate) period it
# answers: the plant integrates period k only with the command stamped t_k.

std_msgs/Header header

float64 torque          # wheel torque tau_wheel = k * i applied to the wheel pair [N·m]
float64 motor_current   # motor current i behind the torque [A]; NaN when not modelled

# Controller state that produced the command (same constants as ControllerStatus).
uint8 controller_state

# Per-run commander token [-]: the plant integrates a command only when this equals its own
# command_token (scripts/graph.py draws one per run and gives it to the plant and the
# controller), so a stray publisher, another run or a replayed bag cannot drive the wheels.
uint64 token
