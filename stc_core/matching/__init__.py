"""Matching (paper §6): rest pose, forward kinematics, views and the matcher."""
