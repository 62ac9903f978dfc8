# Power-system telemetry of the rover (sunsync /power/telemetry).
# Index 0 of each pair is solar array A (bus A), index 1 is array B (bus B).
std_msgs/Header header
float64[2] array_input_w    # electrical power delivered by each solar array into its MPPT (W)
float64[2] mppt_output_w    # power out of each maximum-power-point tracker onto its bus (W)
float64 load_w              # total electrical load on the buses, locomotion included (W)
float64 locomotion_w        # of which drive and steering motors (W)
