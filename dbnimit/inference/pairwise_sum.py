"""numpy's float64 sum of a mostly-zero array computed from its nonzero entries alone, bit for bit.

``np.sum`` of a contiguous float64 array adds pairwise (blocks of at most 128 in 8 lanes, halves split at a
multiple of 8). The obstacle hinge rows are kept sparse (:class:`dbnimit.inference.problem.StackedResidual`), but the
optimisers decide on differences of costs near 1e-12 of the cost, so a sum in another order moves plans (a pouring
plan's NLL by 4e-4 after 480 steps). Adding a zero changes no float, so the sum over the dense layout is the same tree
over the leaves that hold a nonzero entry: :func:`sparse_sum` evaluates that tree, lanes and leaves vectorised, and
returns exactly what ``np.sum`` of the dense array returns (tests/test_sparse_residual.py checks it against numpy).
"""

from __future__ import annotations

from functools import lru_cache

import numpy as np

__all__ = ["sparse_sum"]

_BLOCK = 128  # numpy's PW_BLOCKSIZE
_LANES = 8  # its unroll


@lru_cache(maxsize=64)
def _tree(n: int) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, tuple, int]:
    """The pairwise tree of an array of ``n``: each 8-element block's leaf (every split is at a multiple of 8), the
    leaves' starts, lengths and node ids, the merges (node, left, right) per level, deepest level first (slices where
    the nodes are consecutive), and the number of nodes."""
    starts, lens, ids = np.zeros(1, np.int64), np.array([n], np.int64), np.zeros(1, np.int64)
    leaf_s, leaf_l, leaf_id, merges = [], [], [], []
    next_id = 1
    while len(starts):
        split = lens > _BLOCK
        leaf_s.append(starts[~split])
        leaf_l.append(lens[~split])
        leaf_id.append(ids[~split])
        s, size, node = starts[split], lens[split], ids[split]
        half = size // 2
        half -= half % _LANES
        m = len(s)
        if m:
            consecutive = bool(np.all(np.diff(node) == 1))
            merges.append((slice(int(node[0]), int(node[0]) + m) if consecutive else node,
                           slice(next_id, next_id + m), slice(next_id + m, next_id + 2 * m)))
        ids = np.arange(next_id, next_id + 2 * m)
        next_id += 2 * m
        starts, lens = np.concatenate([s, s + half]), np.concatenate([half, size - half])
    s, size, node = np.concatenate(leaf_s), np.concatenate(leaf_l), np.concatenate(leaf_id)
    order = np.argsort(s, kind="stable")
    s, size, node = s[order], size[order], node[order]
    block_leaf = np.repeat(np.arange(len(s)), (size + _LANES - 1) // _LANES)
    out = (block_leaf, s, size, node)
    for arr in out:
        arr.setflags(write=False)
    return out + (tuple(reversed(merges)), next_id)


def sparse_sum(n: int, positions: np.ndarray, values: np.ndarray) -> float:
    """``float(np.sum(a))`` of the float64 array ``a`` of length ``n`` that is ``values`` at ``positions`` (distinct,
    any order) and 0 elsewhere, bit for bit."""
    positions = np.asarray(positions, dtype=np.int64)
    values = np.asarray(values, dtype=float)
    if n <= 0 or not len(positions):
        return 0.0
    block_leaf, leaf_start, leaf_len, leaf_node, merges, nodes = _tree(int(n))
    leaf = block_leaf[positions // _LANES]
    used, local = np.unique(leaf, return_inverse=True)  # the leaves that hold an entry, each entry's among them
    off = positions - leaf_start[leaf]
    size = leaf_len[leaf]
    lanes_end = size - size % _LANES  # a leaf's first n − n mod 8 go to the 8 lanes (none of a leaf shorter than 8)
    # each used leaf laid out dense: its lane elements at 0 … 127 (8 per row), the rest (< 8) at 128 …
    A = np.zeros((len(used), _BLOCK + _LANES))
    A[local, np.where(off < lanes_end, off, _BLOCK + off - lanes_end)] = values
    # lane j: a sequential sum of the leaf's elements 8·row + j, row by row (cumsum adds in order; the zeros drop out)
    acc = A[:, :_BLOCK].reshape(-1, _BLOCK // _LANES, _LANES).cumsum(axis=1)[:, -1]
    res = ((acc[:, 0] + acc[:, 1]) + (acc[:, 2] + acc[:, 3])) + ((acc[:, 4] + acc[:, 5]) + (acc[:, 6] + acc[:, 7]))
    # then the rest, one by one
    A[:, _BLOCK - 1] = res
    res = A[:, _BLOCK - 1:].cumsum(axis=1)[:, -1]
    total = np.zeros(nodes)
    total[leaf_node[used]] = res
    for node, left, right in merges:
        total[node] = total[left] + total[right]
    return float(total[0])
