"""A batch of grasps as one struct-of-arrays object with named fields."""
from __future__ import annotations

import dataclasses
from dataclasses import dataclass

import numpy as np


def slippery(mu_required, safe_friction: float) -> np.ndarray:
    """Whether grasps needing friction ``mu_required`` need more than ``safe_friction`` (NaN:
    not known, no)."""
    return np.asarray(mu_required) > safe_friction + 1e-9


@dataclass(frozen=True)
class GraspSet:
    """k grasps, best first. Lengths in metres, angles in radians, scores 0-100, all in one frame.

    indices : (k, 2) int64, the contact pair's indices into the boundary points (i < j).
    contacts : (k, 2, 3) float64, Pi and Pj.
    normals : (k, 2, 3) float64, unit boundary normals at Pi and Pj.
    centers : (k, 3) float64, the midpoint of the contacts (the gripper frame's origin).
    closing_axes : (k, 3) float64, unit Pi -> Pj (gripper x).
    approach_axes : (k, 3) float64, unit approach direction (gripper z).
    widths : (k,) float64, |PiPj|.
    thetas : (k, 2) float64, theta_i and theta_j (eqs. 5-6).
    centroid_distances : (k,) float64, d (eq. 10).
    score_angle, score_centroid, scores : (k,) float64, A, B and the ranking score.
    poses : (k, 4, 4) float64, T_frame_gripper (columns x, y, z, origin).
    approach_tilts : (k,) float64, radians: the approach's rotation about the closing axis away
        from the principal plane's normal on the camera side (0 = the paper's approach).
    mu_required : (k,) float64, tan(max(theta_i, theta_j)): the friction coefficient the grasp
        needs for both contact forces to lie in their friction cones.
    depth_offsets : (k,) float64, metres the grasp was moved along its approach from the
        mid-depth contacts (> 0 deeper, < 0 shallower, 0 = not moved); contacts and centre moved
        with it.
    robustness : (k,) float64 in [0, 1], the share of the grasp's 12 perturbed neighbours that
        still pass (reach/hold.py); nan when not evaluated (strategies other than robust).
    pad_widths : (k,) float64, metres: the width at which the pads first touch, from the cloud
        points between them (reach/hold.py); nan when not evaluated.
    moment_arms : (k,) float64, metres: gravity's arm about the closing line from the estimated
        centre of mass (reach/hold.py); nan when not evaluated.
    lever_arms : (k,) float64, metres: the hold strategy's lever arm, from the grasp centre to
        the estimated centre of mass in the outline plane (scoring.lever_arms); nan otherwise.
    pad_patches : (k,) float64, m^2: the smaller pad's contact patch of seen surface, with the
        fingers collision.tip_clearance shorter than described (reach/hold.py pad_touch);
        nan when not evaluated.
    pad_insets : (k,) float64, metres: how far inside the fingertips (the same shorter fingers)
        the middle of the nearer-to-the-tip pad's first touch lies (reach/hold.py pad_touch);
        nan when not evaluated.
    landing_unseen : (k,) float64 in [0, 1], the larger unseen share of the pads' landing zones
        (perception/visibility.py); nan when not measured.
    tiers : (k, 4) int64, each grasp's tier under the ranking policy (method/policy.py):
        (depth, friction, landing, pads), 0 the best of each.
    height_arms : (k,) float64, metres: strategy hold with a support plane, how far the grasp
        centre lies above or below the estimated centre of mass (method/candidates.py
        height_arm); nan otherwise.
    """

    indices: np.ndarray
    contacts: np.ndarray
    normals: np.ndarray
    centers: np.ndarray
    closing_axes: np.ndarray
    approach_axes: np.ndarray
    widths: np.ndarray
    thetas: np.ndarray
    centroid_distances: np.ndarray
    score_angle: np.ndarray
    score_centroid: np.ndarray
    scores: np.ndarray
    poses: np.ndarray
    approach_tilts: np.ndarray
    mu_required: np.ndarray
    depth_offsets: np.ndarray
    robustness: np.ndarray
    pad_widths: np.ndarray
    moment_arms: np.ndarray
    lever_arms: np.ndarray
    pad_patches: np.ndarray
    pad_insets: np.ndarray
    landing_unseen: np.ndarray | None = None
    tiers: np.ndarray | None = None
    height_arms: np.ndarray | None = None

    def __post_init__(self):
        k = len(self.scores)
        for name in ("landing_unseen", "height_arms"):
            if getattr(self, name) is None:
                object.__setattr__(self, name, np.full(k, np.nan))
        if self.tiers is None:
            object.__setattr__(self, "tiers", np.zeros((k, 4), dtype=np.int64))

    def __len__(self) -> int:
        return len(self.scores)

    def slippery(self, safe_friction: float) -> np.ndarray:
        """(k,) bool: the grasps that need a friction coefficient above ``safe_friction``."""
        return slippery(self.mu_required, safe_friction)

    def __getitem__(self, item) -> "GraspSet":
        """Index or slice; always returns a GraspSet (an int gives a set of one)."""
        if isinstance(item, (int, np.integer)):
            item = slice(item, item + 1 if item != -1 else None)
        return GraspSet(**{f.name: getattr(self, f.name)[item] for f in dataclasses.fields(self)})

    @classmethod
    def concatenate(cls, sets: list["GraspSet"]) -> "GraspSet":
        """One set of the grasps of ``sets``, in order."""
        if not sets:
            return cls.empty()
        return cls(**{f.name: np.concatenate([getattr(g, f.name) for g in sets])
                      for f in dataclasses.fields(cls)})

    @classmethod
    def empty(cls) -> "GraspSet":
        shapes = {"indices": (0, 2), "contacts": (0, 2, 3), "normals": (0, 2, 3), "centers": (0, 3),
                  "closing_axes": (0, 3), "approach_axes": (0, 3), "widths": (0,), "thetas": (0, 2),
                  "centroid_distances": (0,), "score_angle": (0,), "score_centroid": (0,),
                  "scores": (0,), "poses": (0, 4, 4), "approach_tilts": (0,), "mu_required": (0,),
                  "depth_offsets": (0,), "robustness": (0,), "pad_widths": (0,),
                  "moment_arms": (0,), "lever_arms": (0,), "pad_patches": (0,), "pad_insets": (0,),
                  "landing_unseen": (0,), "tiers": (0, 4), "height_arms": (0,)}
        return cls(**{k: np.zeros(s, dtype=np.int64 if k in ("indices", "tiers") else np.float64)
                      for k, s in shapes.items()})

    @property
    def rotation_matrices(self) -> np.ndarray:
        """(k, 3, 3) gripper orientations (columns x, y, z)."""
        return self.poses[:, :3, :3]

    def transformed(self, T: np.ndarray) -> "GraspSet":
        """The same grasps expressed in another frame: T (4, 4) maps this frame to the new one."""
        R, t = T[:3, :3], T[:3, 3]
        pts = lambda a: a @ R.T + t  # noqa: E731
        vec = lambda a: a @ R.T  # noqa: E731
        return dataclasses.replace(
            self, contacts=pts(self.contacts), normals=vec(self.normals), centers=pts(self.centers),
            closing_axes=vec(self.closing_axes), approach_axes=vec(self.approach_axes),
            poses=np.einsum("ij,kjl->kil", T, self.poses),
        )
