"""Steering control, D* navigation, the mission executive and health monitor
(not built yet)."""
