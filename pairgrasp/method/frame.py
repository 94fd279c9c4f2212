"""The object's local frame by PCA: centroid O (eq. 9) and principal axes.

The principal plane is spanned by the two largest axes; its normal is the smallest axis.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .._common import REL_TOL, cross
from ..errors import InvalidCloud


@dataclass(frozen=True)
class ObjectFrame:
    """centroid : (3,) float64, metres, cloud frame: O = mean of the points (eq. 9).

    axes : (3, 3) float64, rows are unit principal axes, largest variance first; right-handed
        (axes[2] = axes[0] x axes[1]). axes[2] is the principal plane's normal.
    variances : (3,) float64, m^2, the covariance eigenvalues in the same order.
    """

    centroid: np.ndarray
    axes: np.ndarray
    variances: np.ndarray

    def to_local(self, points: np.ndarray) -> np.ndarray:
        """(N, 3) cloud-frame points -> (N, 3) coordinates along the principal axes."""
        return (points - self.centroid) @ self.axes.T

    @property
    def plane_normal(self) -> np.ndarray:
        return self.axes[2]


def principal_frame(points: np.ndarray, *, rel_tol: float = REL_TOL) -> ObjectFrame:
    """PCA of ``points`` : (N, 3) float64, metres.

    Axis signs are fixed by the sign of the third moment along each of the two largest axes (so
    the frame moves with the cloud under rotation and translation); the third axis completes a
    right-handed frame. Raises InvalidCloud when the points are (numerically) on a line or a point.
    """
    if len(points) < 3:
        raise InvalidCloud(f"need at least 3 points for PCA, got {len(points)}")
    centroid = points.mean(axis=0)
    centred = points - centroid
    cov = centred.T @ centred / len(points)
    evals, evecs = np.linalg.eigh(cov)
    order = np.argsort(evals)[::-1]
    evals = np.clip(evals[order], 0.0, None)
    axes = evecs[:, order].T.copy()
    if evals[0] <= 0 or evals[1] <= rel_tol**2 * evals[0]:
        spread = float(np.sqrt(evals[0]))
        raise InvalidCloud(
            "degenerate cloud: the points lie on a line or a single point "
            f"(principal spreads {spread:.3g} m, {float(np.sqrt(evals[1])):.3g} m); "
            "an outline needs a 2D extent"
        )
    for a in range(2):
        m3 = np.sum((centred @ axes[a]) ** 3)
        if m3 < 0:
            axes[a] = -axes[a]
    axes[2] = cross(axes[0], axes[1])
    axes[2] /= np.linalg.norm(axes[2])
    return ObjectFrame(centroid=centroid, axes=axes, variances=evals)


def support_frame(points: np.ndarray, up: np.ndarray, *, rel_tol: float = REL_TOL) -> ObjectFrame:
    """The frame of an object standing on a support plane whose unit normal (pointing to the free
    side) is ``up`` : (3,): the outline plane is parallel to the support, through the centroid, so
    the outline is the object's footprint seen from above and every pair closes horizontally.

    axes[2] = up; axes[0], axes[1] are the principal axes of the points projected onto the
    support plane (largest first, signs by the third moment as in principal_frame). variances are
    along these axes. Raises InvalidCloud when the footprint is (numerically) a line or a point.
    """
    if len(points) < 3:
        raise InvalidCloud(f"need at least 3 points for PCA, got {len(points)}")
    up = np.asarray(up, dtype=np.float64)
    up = up / np.linalg.norm(up)
    centroid = points.mean(axis=0)
    centred = points - centroid
    flat = centred - np.outer(centred @ up, up)
    evals, evecs = np.linalg.eigh(flat.T @ flat / len(points))
    order = np.argsort(evals)[::-1][:2]                 # the two in-plane directions
    a0 = evecs[:, order[0]]
    if evals[order[0]] <= 0 or evals[order[1]] <= rel_tol**2 * evals[order[0]]:
        raise InvalidCloud(
            "degenerate footprint: the points seen from above lie on a line or a single point "
            f"(spreads {float(np.sqrt(max(evals[order[0]], 0))):.3g} m, "
            f"{float(np.sqrt(max(evals[order[1]], 0))):.3g} m)")
    if np.sum((centred @ a0) ** 3) < 0:
        a0 = -a0
    a1 = cross(up, a0)
    if np.sum((centred @ a1) ** 3) < 0:       # keep right-handed: flip a0 and a1 together
        a0, a1 = -a0, -a1
    axes = np.stack([a0, a1, up])
    variances = np.array([np.mean((centred @ a) ** 2) for a in axes])
    return ObjectFrame(centroid=centroid, axes=axes, variances=variances)
