"""Simulation of the paper's experiment in pybullet: world, hand, trials, benchmark."""
