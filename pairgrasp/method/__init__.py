"""The paper's method on one object's cloud, one module per step, in order:

1. frame.py: PCA frame, the principal (or support-parallel) plane (eqs. 9-10);
2. boundary.py: projection onto the plane and the concave-hull outline;
3. normals.py: PCA normals at the boundary points (eq. 3);
4. pairs.py: boundary pairs no wider than (1 - margin) x the opening (eq. 2);
5. scoring.py: A (normal angle, eqs. 4-8), B (centroid distance, eqs. 9-12), C (eq. 14);
6. pose.py: the gripper pose of a pair; grasps.py: a batch of grasps;
7. planner.py: the driver, ``plan``: the steps above, then the reachability checks (reach/).
"""
