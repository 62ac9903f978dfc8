# Laser virtual bumper (sunsync /bumper): the nearest obstacle inside the stopping envelope.
std_msgs/Header header
bool obstacle           # true when an obstacle is inside the envelope; range_m and bearing_rad are then valid
float64 range_m         # distance to the nearest obstacle in the envelope (m)
float64 bearing_rad     # its bearing in the header frame, counter-clockwise from x (rad)
bool stop               # true when the bumper commands the rover to stop
