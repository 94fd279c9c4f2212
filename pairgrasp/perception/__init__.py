"""Perception (the paper's preprocessing, steps 1-4): from what the camera gives to object clouds.

- camera.py: intrinsics, extrinsic, depth images, back-projection;
- cloud_io.py: cloud files, point arrays checked at the boundary;
- scene_input.py: a depth image or a cloud placed in the scene frame (``load_scene``);
- segmentation.py: support-plane removal, voxel grid, denoising, Euclidean clustering, target;
- visibility.py: what a single view saw to be free space.
"""
