"""Pose and camera maths (numpy, scipy)."""
