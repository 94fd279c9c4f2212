"""Candidate pairs (eqs. 1-2): every boundary pair with 0 < |PiPj| <= max_width.

The pairs are found with a k-d tree radius query, never by testing all n^2 pairs: SciPy's
``cKDTree`` partitions the boundary points; a dual-tree walk over its nodes drops every pair of
nodes whose bounding boxes are farther apart than ``max_width`` and keeps the rest as blocks; a
compiled kernel (kernels.py) counts the admissible point pairs inside the kept blocks.
scoring.score_candidates then writes and scores them in one pass over the same blocks (the only
place the pairs are written out). The output is deterministic: the same points give the same
pairs in the same order.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.spatial import cKDTree

from ..kernels import kernel

LEAF_SIZE = 64


@dataclass(frozen=True)
class PairBlocks:
    """The k-d tree radius query's result before the pairs are written out.

    ordered : (n, 3) float64, the points in tree order; perm : (n,) int64, tree position ->
    index into the input. blocks : (b, 5) int64, [a_start, a_end, b_start, b_end, same] ranges of
    tree positions whose point pairs may be admissible. offsets : (b + 1,) int64, where each
    block's admissible pairs start in the output (offsets[-1] = their total). r2, min2 : the squared
    width limits.
    """

    ordered: np.ndarray
    perm: np.ndarray
    blocks: np.ndarray
    offsets: np.ndarray
    r2: float
    min2: float

    @property
    def count(self) -> int:
        return int(self.offsets[-1])


def pair_blocks(points: np.ndarray, max_width: float, *, min_width: float = 0.0) -> PairBlocks:
    """Run the k-d tree radius query on ``points`` : (n, 3) float64, metres, and count the
    admissible pairs (min_width <= |PiPj| <= max_width, |PiPj| > 0) of every kept block."""
    points = np.ascontiguousarray(points, dtype=np.float64)
    r2 = float(max_width) ** 2
    min2 = float(min_width) ** 2
    if len(points) < 2:
        z = np.zeros((0, 5), dtype=np.int64)
        return PairBlocks(points, np.arange(len(points)), z, np.zeros(1, np.int64), r2, min2)
    tree = cKDTree(points, leafsize=LEAF_SIZE)
    perm = np.ascontiguousarray(tree.indices, dtype=np.int64)
    ordered = points[perm]
    blocks = _node_blocks(tree, ordered, max_width)
    offsets = np.zeros(len(blocks) + 1, dtype=np.int64)
    if len(blocks):
        np.cumsum(_count_block_pairs(ordered, blocks, r2, min2), out=offsets[1:])
    return PairBlocks(ordered, perm, blocks, offsets, r2, min2)


def _node_blocks(tree: cKDTree, ordered: np.ndarray, radius: float) -> np.ndarray:
    """Dual-tree walk: (b, 5) int64 blocks [a_start, a_end, b_start, b_end, same] of tree positions
    whose node boxes may hold pairs within ``radius``. ``same`` marks a node paired with itself."""
    starts, ends, children = [], [], []

    def flatten(node) -> int:
        my_id = len(starts)
        starts.append(node.start_idx)
        ends.append(node.end_idx)
        children.append([-1, -1])
        if node.lesser is not None and node.greater is not None:
            children[my_id] = [flatten(node.lesser), flatten(node.greater)]
        return my_id

    flatten(tree.tree)
    starts_a = np.asarray(starts, dtype=np.int64)
    ends_a = np.asarray(ends, dtype=np.int64)
    child = np.asarray(children, dtype=np.int64).reshape(-1, 2)
    boxes = _node_boxes(ordered, starts_a, ends_a)
    return _walk(starts_a, ends_a, child, boxes, radius * radius, LEAF_SIZE)


@kernel("float64[:, :, ::1]", "float64[:, ::1]", "int64[::1]", "int64[::1]")
def _node_boxes(p, starts, ends):
    """(nodes, 2, 3) bounding boxes [mins, maxs] of each node's points."""
    out = np.empty((starts.shape[0], 2, 3))
    for n in range(starts.shape[0]):
        for d in range(3):
            lo = np.inf
            hi = -np.inf
            for t in range(starts[n], ends[n]):
                lo = min(lo, p[t, d])
                hi = max(hi, p[t, d])
            out[n, 0, d] = lo
            out[n, 1, d] = hi
    return out


@kernel("int64[:, ::1]", "int64[::1]", "int64[::1]", "int64[:, ::1]", "float64[:, :, ::1]",
        "float64", "int64")
def _walk(starts, ends, child, boxes, r2, leaf_size):
    out = np.empty((64, 5), dtype=np.int64)
    n_out = 0
    stack = np.empty((4 * starts.shape[0] + 8, 2), dtype=np.int64)
    stack[0, 0] = 0
    stack[0, 1] = 0
    top = 1
    while top > 0:
        if top + 3 > stack.shape[0]:
            bigger = np.empty((2 * stack.shape[0], 2), dtype=np.int64)
            bigger[:top] = stack[:top]
            stack = bigger
        top -= 1
        a = stack[top, 0]
        b = stack[top, 1]
        emit = False
        same = a == b
        if same:
            if child[a, 0] < 0 or ends[a] - starts[a] <= leaf_size:
                emit = True
            else:
                la, ga = child[a, 0], child[a, 1]
                stack[top, 0], stack[top, 1] = la, la
                stack[top + 1, 0], stack[top + 1, 1] = la, ga
                stack[top + 2, 0], stack[top + 2, 1] = ga, ga
                top += 3
                continue
        else:
            gap2 = 0.0
            span2 = 0.0
            for d in range(3):
                g = max(0.0, max(boxes[a, 0, d] - boxes[b, 1, d], boxes[b, 0, d] - boxes[a, 1, d]))
                s = max(boxes[a, 1, d] - boxes[b, 0, d], boxes[b, 1, d] - boxes[a, 0, d])
                gap2 += g * g
                span2 += s * s
            if gap2 > r2:
                continue
            a_leaf = child[a, 0] < 0
            b_leaf = child[b, 0] < 0
            if span2 <= r2 or (a_leaf and b_leaf):
                emit = True
            elif b_leaf or (not a_leaf and ends[a] - starts[a] >= ends[b] - starts[b]):
                stack[top, 0], stack[top, 1] = child[a, 0], b
                stack[top + 1, 0], stack[top + 1, 1] = child[a, 1], b
                top += 2
                continue
            else:
                stack[top, 0], stack[top, 1] = a, child[b, 0]
                stack[top + 1, 0], stack[top + 1, 1] = a, child[b, 1]
                top += 2
                continue
        if emit:
            if n_out == out.shape[0]:
                bigger = np.empty((2 * n_out, 5), dtype=np.int64)
                bigger[:n_out] = out
                out = bigger
            out[n_out, 0] = starts[a]
            out[n_out, 1] = ends[a]
            out[n_out, 2] = starts[b]
            out[n_out, 3] = ends[b]
            out[n_out, 4] = 1 if same else 0
            n_out += 1
    return out[:n_out].copy()


@kernel(inline="always")
def _admissible(p, i, j, r2, min2):
    dx = p[j, 0] - p[i, 0]
    dy = p[j, 1] - p[i, 1]
    dz = p[j, 2] - p[i, 2]
    w2 = dx * dx + dy * dy + dz * dz
    return w2 > 0.0 and w2 <= r2 and w2 >= min2


@kernel("int64[::1]", "float64[:, ::1]", "int64[:, ::1]", "float64", "float64")
def _count_block_pairs(p, blocks, r2, min2):
    counts = np.zeros(blocks.shape[0], dtype=np.int64)
    for b in range(blocks.shape[0]):
        sa, ea, sb, eb, same = blocks[b, 0], blocks[b, 1], blocks[b, 2], blocks[b, 3], blocks[b, 4]
        c = 0
        for i in range(sa, ea):
            j0 = i + 1 if same else sb
            for j in range(j0, eb):
                if _admissible(p, i, j, r2, min2):
                    c += 1
        counts[b] = c
    return counts
