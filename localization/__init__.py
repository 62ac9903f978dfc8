"""Pose fusion in a GTSAM factor graph, and trajectory accuracy metrics."""
