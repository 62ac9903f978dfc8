"""The world: the fast kinematic world, and the pybullet physics world (terrain
tiles, rocks, the Hyperion rover, its sensors, power truth and comm link). Only the
application (`sunsync`) imports it."""
