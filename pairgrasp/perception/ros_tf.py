"""The ``/tf`` and ``/tf_static`` tree of a ROS bag: T_base_frame at a stamp.

Each ``geometry_msgs/TransformStamped`` is one edge of the tree: ``header.frame_id`` the parent,
``child_frame_id`` the child, the transform the child's pose in the parent (T_parent_child). A
static edge (``/tf_static``) holds at every time; a moving one is interpolated between its two
samples nearest the stamp (translation linearly, rotation by slerp), as tf2 does. Outside a
moving edge's samples the nearest sample is used when it lies within ``TF_TOLERANCE``, else the
lookup fails naming the edge and the times (tf2 would refuse to extrapolate at all).

Times are nanoseconds; frame names lose a leading "/" (ROS 1's "/base_link" is "base_link").
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from scipy.spatial.transform import Rotation, Slerp

from ..errors import CameraError

TF_TOLERANCE = 100_000_000   # ns: a moving link's nearest sample is used this far outside its samples


def frame_name(name: str) -> str:
    """A tf frame name as tf2 compares it: without a leading '/'."""
    return str(name).lstrip("/")


@dataclass
class _Edge:
    """The samples of one parent -> child link: times (ns), translations (n, 3), quaternions
    (n, 4) x y z w."""

    parent: str
    static: bool
    times: list = field(default_factory=list)
    translations: list = field(default_factory=list)
    quaternions: list = field(default_factory=list)

    def add(self, stamp: int, t, q) -> None:
        if self.static:            # a static link holds at every time: the last one given
            self.times, self.translations, self.quaternions = [stamp], [t], [q]
            return
        self.times.append(stamp)
        self.translations.append(t)
        self.quaternions.append(q)

    def freeze(self) -> None:
        order = np.argsort(np.asarray(self.times, dtype=np.int64), kind="stable")
        self.times = np.asarray(self.times, dtype=np.int64)[order]
        self.translations = np.asarray(self.translations, dtype=float)[order]
        self.quaternions = np.asarray(self.quaternions, dtype=float)[order]

    def at(self, stamp: int, child: str) -> np.ndarray:
        """T_parent_child (4, 4) at ``stamp``."""
        times = self.times
        k = 0 if self.static else int(np.searchsorted(times, stamp))
        if self.static or (k < len(times) and times[k] == stamp):
            return self._sample(k)
        if k == 0 or k == len(times):
            near = 0 if k == 0 else len(times) - 1
            if abs(int(times[near]) - stamp) > TF_TOLERANCE:
                raise CameraError(
                    f"tf {self.parent} -> {child} is recorded from {times[0] / 1e9:.3f} s to "
                    f"{times[-1] / 1e9:.3f} s, and the image is stamped {stamp / 1e9:.3f} s: more "
                    f"than {TF_TOLERANCE / 1e9:g} s outside, no transform to use")
            return self._sample(near)
        t0, t1 = int(times[k - 1]), int(times[k])
        s = (stamp - t0) / (t1 - t0)
        slerp = Slerp([0.0, 1.0], Rotation.from_quat(self.quaternions[k - 1:k + 1]))
        T = np.eye(4)
        T[:3, :3] = slerp([s]).as_matrix()[0]
        T[:3, 3] = (1 - s) * self.translations[k - 1] + s * self.translations[k]
        return T

    def _sample(self, k: int) -> np.ndarray:
        T = np.eye(4)
        T[:3, :3] = Rotation.from_quat(self.quaternions[k]).as_matrix()
        T[:3, 3] = self.translations[k]
        return T


class TfTree:
    """The tf tree of a recording (see the module docstring): ``add`` every transform, then
    ``lookup(base, frame, stamp)``."""

    def __init__(self):
        self.edges: dict[str, _Edge] = {}      # child -> its link to its parent
        self._frozen = False

    def add(self, parent: str, child: str, stamp: int, translation, quaternion, *,
            static: bool) -> None:
        parent, child = frame_name(parent), frame_name(child)
        q = np.asarray(quaternion, dtype=float)
        if not (np.isfinite(q).all() and np.linalg.norm(q) > 1e-9 and
                np.isfinite(np.asarray(translation, dtype=float)).all()):
            return                  # a broken sample is no transform (tf2 drops it too)
        edge = self.edges.get(child)
        if edge is None or edge.parent != parent or edge.static != static:
            edge = self.edges[child] = _Edge(parent, static)   # re-parented: the latest wins
        edge.add(int(stamp), [float(v) for v in translation], q / np.linalg.norm(q))
        self._frozen = False

    def _freeze(self) -> None:
        if not self._frozen:
            for edge in self.edges.values():
                edge.freeze()
            self._frozen = True

    def frames(self) -> set[str]:
        return set(self.edges) | {e.parent for e in self.edges.values()}

    def _up(self, frame: str) -> list[str]:
        """frame, its parent, ..., the root of its tree."""
        path = [frame]
        while path[-1] in self.edges and len(path) <= len(self.edges):
            path.append(self.edges[path[-1]].parent)
        return path

    def chain(self, base: str, frame: str) -> tuple[list[str], list[str]]:
        """The frames from ``base`` and from ``frame`` up to their common ancestor (each list
        ending there); CameraError naming the two frames when no chain joins them."""
        base, frame = frame_name(base), frame_name(frame)
        known = self.frames()
        for name, what in ((base, "--base-frame"), (frame, "the image's frame_id")):
            if name not in known:
                listed = ", ".join(sorted(known)[:12]) or "none: the bag has no /tf or /tf_static"
                raise CameraError(f"no tf chain from {base} to {frame}: {what} {name} is not in "
                                  f"the bag's tf tree (its frames: {listed})")
        up_base, up_frame = self._up(base), self._up(frame)
        common = next((f for f in up_frame if f in set(up_base)), None)
        if common is None:
            raise CameraError(f"no tf chain from {base} to {frame}: their trees are not joined "
                              f"({base} is under {up_base[-1]}, {frame} under {up_frame[-1]})")
        return up_base[:up_base.index(common) + 1], up_frame[:up_frame.index(common) + 1]

    def lookup(self, base: str, frame: str, stamp: int) -> np.ndarray:
        """T_base_frame (4, 4) at ``stamp`` (ns): the pose of ``frame`` in ``base``."""
        self._freeze()
        up_base, up_frame = self.chain(base, frame)
        return np.linalg.inv(self._to_top(up_base, stamp)) @ self._to_top(up_frame, stamp)

    def _to_top(self, path: list[str], stamp: int) -> np.ndarray:
        """T_top_first for a path first, its parent, ..., top."""
        T = np.eye(4)
        for child in path[:-1]:
            T = self.edges[child].at(stamp, child) @ T
        return T
