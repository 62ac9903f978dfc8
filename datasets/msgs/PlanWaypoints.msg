# The mission plan with times, speeds, energies and actions (sunsync /plan/waypoints).
std_msgs/Header header
PlanWaypoint[] waypoints
