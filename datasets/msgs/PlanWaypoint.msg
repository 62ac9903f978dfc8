# One scheduled waypoint of a Sun-synchronous plan, in the frame of the enclosing PlanWaypoints.
string ACTION_DRIVE=drive
string ACTION_CHARGE=charge
string ACTION_WAIT=wait
builtin_interfaces/Time stamp   # time the plan schedules the rover at this waypoint
float64 x_m                     # position east in the frame (m)
float64 y_m                     # position north in the frame (m)
float64 speed_mps               # planned speed on the leg that ends here (m/s)
float64 energy_wh               # battery energy the plan predicts at this waypoint (Wh)
string action                   # one of ACTION_DRIVE, ACTION_CHARGE, ACTION_WAIT
