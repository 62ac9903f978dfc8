"""Navigation: D* Lite over the traversability grid (built); steering arcs, the
navigation cycle, the mission executive and the health monitor come next."""
