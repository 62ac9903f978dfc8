"""Stereo traversability mapping and the laser virtual bumper (not built yet)."""
