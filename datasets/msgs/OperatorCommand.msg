# A command from the operator (sunsync /operator/command): a mode request, a teleoperation
# arc, wheel speeds, or a combination. Fields are valid only where their flag says so.
std_msgs/Header header
string requested_mode           # sunsync AutonomyMode name, e.g. "SAFEGUARDED_TELEOP"; empty for no request
bool has_arc
float64 speed_mps               # teleoperation arc: forward speed (m/s)
float64 yaw_rate_radps          # teleoperation arc: yaw rate (rad/s), speed / radius
bool has_wheel_speeds
float64[4] wheel_speeds_radps   # front left, front right, rear left, rear right (rad/s)
