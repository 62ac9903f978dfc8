"""The world: the fast kinematic world now, the pybullet world later. Only the
application (`sunsync`) imports it."""
