"""Built-in synthetic objects for the demo, the tests and the benchmarks.

Meshes are (vertices (V, 3) float64 metres, faces (F, 3) int64) in the object's own frame, z up,
resting on z = 0. ``_common.sample_surface`` turns one into a seeded surface point cloud.
"""
from __future__ import annotations

import numpy as np
from scipy.interpolate import PchipInterpolator

from .._common import sample_surface

# A bottle-like revolving body with the paper's height (0.183 m): a gently barrelled body around
# the centroid's height and a straight narrow neck. (z, r) control points, metres.
REVOLVING_BODY_PROFILE = (
    (0.000, 0.028), (0.020, 0.0312), (0.050, 0.0345), (0.080, 0.0360), (0.110, 0.0345),
    (0.130, 0.0240), (0.150, 0.0130), (0.183, 0.0130),
)


def profile_radius(profile, z) -> np.ndarray:
    """The radius r(z) of a revolving body's (z, r) control points (metres), PCHIP-interpolated
    (monotone between control points: no overshoot)."""
    prof = np.asarray(profile, dtype=np.float64)
    return PchipInterpolator(prof[:, 0], prof[:, 1])(z)


def lathe(profile, *, segments: int = 96, rings: int = 120):
    """A closed revolving body about z from (z, r) control points (metres), PCHIP-interpolated.

    Returns vertices (V, 3), faces (F, 3): the side surface plus bottom and top caps.
    """
    prof = np.asarray(profile, dtype=np.float64)
    z = np.linspace(prof[0, 0], prof[-1, 0], rings)
    r = profile_radius(prof, z)
    phi = np.linspace(0.0, 2 * np.pi, segments, endpoint=False)
    verts = np.stack([np.outer(r, np.cos(phi)), np.outer(r, np.sin(phi)),
                      np.repeat(z[:, None], segments, axis=1)], axis=-1).reshape(-1, 3)
    faces = []
    for a in range(rings - 1):
        for s in range(segments):
            v0 = a * segments + s
            v1 = a * segments + (s + 1) % segments
            v2 = v0 + segments
            v3 = v1 + segments
            faces += [(v0, v1, v3), (v0, v3, v2)]
    bottom = len(verts)
    top = bottom + 1
    verts = np.vstack([verts, [[0, 0, z[0]], [0, 0, z[-1]]]])
    last = (rings - 1) * segments
    for s in range(segments):
        faces.append((bottom, (s + 1) % segments, s))
        faces.append((top, last + s, last + (s + 1) % segments))
    return verts, np.asarray(faces, dtype=np.int64)


def revolving_body(scale: float = 1.0, **kwargs):
    """The demo's revolving body (height 0.183 m at scale 1), as a mesh."""
    v, f = lathe(REVOLVING_BODY_PROFILE, **kwargs)
    return v * scale, f


def box(size=(0.05, 0.03, 0.08)):
    """An axis-aligned box resting on z = 0, centred in x and y. size : (3,) metres."""
    sx, sy, sz = (float(s) for s in size)
    v = np.array([[x, y, z] for z in (0, sz) for y in (-sy / 2, sy / 2) for x in (-sx / 2, sx / 2)])
    f = np.array([[0, 2, 1], [1, 2, 3], [4, 5, 6], [5, 7, 6], [0, 1, 4], [1, 5, 4],
                  [2, 6, 3], [3, 6, 7], [0, 4, 2], [2, 4, 6], [1, 3, 5], [3, 7, 5]])
    return v, f


def revolving_body_cloud(n: int = 20000, *, seed=0, noise: float = 0.0005, scale: float = 1.0):
    """The demo cloud: the revolving body's surface, n points, metres, object frame."""
    v, f = revolving_body(scale)
    return sample_surface(v, f, n, seed=seed, noise=noise)


# ---------------------------------------------------------------------------- workpieces
# Industrial workpieces like the paper's Fig. 15, as unions of convex parts (so a physics engine
# can use them exactly): ("box", centre (3,), size (3,)) or ("cylinder", centre (3,), radius,
# height), metres, object frame, resting on z = 0.
WORKPIECES = {
    # an L-bracket lying on its 0.06 m leg: a 0.10 x 0.03 x 0.008 plate and an upright 0.008 x 0.03 x 0.06
    "l-bracket": [("box", (0.0, 0.0, 0.004), (0.10, 0.03, 0.008)),
                  ("box", (-0.046, 0.0, 0.038), (0.008, 0.03, 0.06))],
    # a T-profile standing on its flange: flange 0.07 x 0.025 x 0.01, web 0.01 x 0.025 x 0.07
    "t-profile": [("box", (0.0, 0.0, 0.005), (0.07, 0.025, 0.01)),
                  ("box", (0.0, 0.0, 0.045), (0.012, 0.025, 0.07))],
    # a stepped shaft standing upright: radii 0.025 / 0.017 / 0.011 m
    "stepped-shaft": [("cylinder", (0.0, 0.0, 0.02), 0.025, 0.04),
                      ("cylinder", (0.0, 0.0, 0.065), 0.017, 0.05),
                      ("cylinder", (0.0, 0.0, 0.11), 0.011, 0.04)],
}


def cylinder(radius: float, height: float, *, segments: int = 48, z0: float = 0.0):
    """A closed cylinder about z from z0 to z0 + height."""
    return lathe(((z0, radius), (z0 + height, radius)), segments=segments, rings=2)


def hex_prism(across_flats: float = 0.045, height: float = 0.03):
    """A hexagonal prism standing on z = 0 (a nut blank), as a mesh."""
    r = across_flats / np.sqrt(3.0)
    return lathe(((0.0, r), (height, r)), segments=6, rings=2)


def parts_mesh(parts):
    """One mesh (vertices, faces) from convex parts (see WORKPIECES)."""
    verts, faces, off = [], [], 0
    for part in parts:
        if part[0] == "box":
            _, c, size = part
            v, f = box(size)
            v = v + np.asarray(c) - [0, 0, size[2] / 2]
        else:
            _, c, radius, height = part
            v, f = cylinder(radius, height, z0=c[2] - height / 2)
            v = v + [c[0], c[1], 0.0]
        verts.append(v)
        faces.append(f + off)
        off += len(v)
    return np.vstack(verts), np.vstack(faces)


def workpiece(name: str):
    """A named workpiece's mesh."""
    if name == "hex-prism":
        return hex_prism()
    return parts_mesh(WORKPIECES[name])
