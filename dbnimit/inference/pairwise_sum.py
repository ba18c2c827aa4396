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
def _tree(n: int) -> tuple[np.ndarray, np.ndarray, np.ndarray, tuple, int]:
    """The pairwise tree of an array of ``n``: each 8-element block's leaf (every split is at a multiple of 8), the
    leaves' starts, lengths and node ids, the merges (node, left, right) per level, deepest level first, and the
    number of nodes."""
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
        left, right = next_id + np.arange(m), next_id + m + np.arange(m)
        next_id += 2 * m
        if m:
            merges.append((node, left, right))
        starts, lens, ids = np.concatenate([s, s + half]), np.concatenate([half, size - half]), np.concatenate([left, right])
    s, size, node = np.concatenate(leaf_s), np.concatenate(leaf_l), np.concatenate(leaf_id)
    order = np.argsort(s, kind="stable")
    s, size, node = s[order], size[order], node[order]
    block_leaf = np.repeat(np.arange(len(s)), (size + _LANES - 1) // _LANES)
    out = (block_leaf, s, size, node)
    for arr in out:
        arr.setflags(write=False)
    return out + (tuple(reversed(merges)), next_id)


def _group_starts(keys: np.ndarray) -> np.ndarray:
    """For sorted ``keys``: the index of the first element of each element's run of equal keys."""
    first = np.r_[True, keys[1:] != keys[:-1]]
    return np.maximum.accumulate(np.where(first, np.arange(len(keys)), 0))


def sparse_sum(n: int, positions: np.ndarray, values: np.ndarray) -> float:
    """``float(np.sum(a))`` of the float64 array ``a`` of length ``n`` that is ``values`` at ``positions`` (distinct,
    any order) and 0 elsewhere, bit for bit."""
    positions = np.asarray(positions, dtype=np.int64)
    values = np.asarray(values, dtype=float)
    if n <= 0 or not len(positions):
        return 0.0
    order = np.argsort(positions, kind="stable")
    p, v = positions[order], values[order]
    block_leaf, leaf_start, leaf_len, leaf_node, merges, nodes = _tree(int(n))
    leaf = block_leaf[p // _LANES]
    first = np.r_[True, leaf[1:] != leaf[:-1]]
    used = leaf[first]  # the leaves that hold an entry, and each entry's among them
    local = np.cumsum(first) - 1
    off = p - leaf_start[leaf]
    size = leaf_len[leaf]
    main = off < np.where(size >= _LANES, size - size % _LANES, 0)
    # the 8 lanes, each a sequential sum over its elements in order (x + 0 is x: the zeros drop out): lane j of a leaf
    # adds its elements 8·row + j row by row
    acc = np.zeros((len(used), _LANES))
    m_local, m_off, m_v = local[main], off[main], v[main]
    row = m_off // _LANES
    by_row = np.argsort(row, kind="stable")
    bounds = np.searchsorted(row[by_row], np.arange(_BLOCK // _LANES + 1))
    for r in range(_BLOCK // _LANES):
        sel = by_row[bounds[r]:bounds[r + 1]]
        if len(sel):
            acc[m_local[sel], m_off[sel] % _LANES] += m_v[sel]
    res = ((acc[:, 0] + acc[:, 1]) + (acc[:, 2] + acc[:, 3])) + ((acc[:, 4] + acc[:, 5]) + (acc[:, 6] + acc[:, 7]))
    # the rest of each leaf (its last n mod 8, or all of a leaf shorter than 8), added one by one after the lanes
    rest = ~main
    r_local, r_v = local[rest], v[rest]
    rank = np.arange(len(r_local)) - _group_starts(r_local)
    for r in range(int(rank.max()) + 1 if len(rank) else 0):
        sel = rank == r
        res[r_local[sel]] += r_v[sel]
    total = np.zeros(nodes)
    total[leaf_node[used]] = res
    for node, left, right in merges:
        total[node] = total[left] + total[right]
    return float(total[0])
