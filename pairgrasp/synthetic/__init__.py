"""Synthetic inputs for the demo, the tests and the benchmarks: meshes (shapes.py), rendered
tabletop scenes and camera poses (scenes.py), and the built-in model set (models.py)."""
