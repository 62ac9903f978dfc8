# Mission executive status (sunsync /executive/status).
std_msgs/Header header
int32 goal_index            # index of the waypoint being driven to; -1 before the first
float64 schedule_slack_s    # time ahead of schedule (s); negative when behind
float64 energy_margin_wh    # battery energy above the plan's reserve (Wh)
int32 replans               # number of replans so far in this mission
