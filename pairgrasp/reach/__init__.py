"""Reachability beyond the paper: the gripper's geometry (gripper.py; its parameters and presets
are config.GripperParams / config.PRESETS) and the collision check of the open gripper and its
approach against the scene (collision.py)."""
