"""Recognition and pose (the paper's steps 5-6): a model database, SAC-IA (FPFH) + ICP
registration of each observed object to it, and pose-error metrics.

- database.py: models sampled on their outer surface, outward normals, FPFH, the cache;
- features.py: normals and FPFH of models and views;
- registration.py: ``recognize``, RANSAC / axis hypotheses / re-check / choice / ICP;
- metrics.py: rotation errors modulo a model's symmetries.
"""
from .database import CACHE_NAME, Model, ModelDatabaseError, build_database
from .metrics import rotation_error, symmetry_rotations
from .registration import Match, recognize

__all__ = ["CACHE_NAME", "Model", "ModelDatabaseError", "build_database", "Match", "recognize",
           "rotation_error", "symmetry_rotations"]
