# A simulated contact that counts as a collision (sunsync /ground_truth/collisions, sim only).
std_msgs/Header header
string body_a                   # rover link in contact, e.g. "front_axle"
string body_b                   # the other body, e.g. "rock_17" or "terrain"
geometry_msgs/Point position    # contact point in the header frame (m)
geometry_msgs/Vector3 normal    # unit contact normal in the header frame, from body_b to body_a
float64 normal_force_n          # normal force (N)
float64 penetration_m           # penetration depth, positive when overlapping (m)
