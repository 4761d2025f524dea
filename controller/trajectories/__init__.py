"""Trajectory generation: reference type, speed planner, shapes and the YAML loader."""
