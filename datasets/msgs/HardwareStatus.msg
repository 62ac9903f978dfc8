# Low-level hardware state (sunsync /hardware/status).
# Motor order in the 4-element arrays: front left, front right, rear left, rear right.
std_msgs/Header header
bool axle_limit_switch          # true while the front-axle yaw limit switch is pressed
bool[4] amplifier_enabled       # motor amplifier enable lines
float64[4] motor_current_a      # motor currents (A)
string[] temperature_names      # one name per temperature sensor, e.g. "battery_a"
float64[] temperature_c         # matching temperatures (degrees Celsius)
