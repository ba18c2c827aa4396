"""The broad phase's fast paths against brute force: the grid's cell lookup lists every obstacle whose cell holds a
point (points outside the grid: none), in 2-D and 3-D, and the swept rows computed with exact distances within their
margin only equal the rows computed with every clearance exact up to the judge's bound."""

from __future__ import annotations

import numpy as np
import pytest

from dbnimit.geometry import ObstacleArrays, ObstacleGrid, near_pairs, pair_distances
from dbnimit.scene import Sphere


def _brute_candidates(grid: ObstacleGrid, flat: np.ndarray) -> set[tuple[int, int]]:
    """(point, obstacle) of every obstacle listed in each point's cell, cell by cell from the grid's own tables."""
    out = set()
    for p, x in enumerate(flat):
        idx = np.floor((x - grid.origin) / grid.h).astype(int)
        if np.any(idx < 0) or np.any(idx >= grid.dims):
            continue
        c = int(np.ravel_multi_index(tuple(idx), tuple(grid.dims)))
        out |= {(p, int(o)) for o in grid.owners[grid.starts[c]:grid.starts[c] + grid.counts[c]]}
    return out


@pytest.mark.parametrize("dim", [2, 3])
def test_grid_candidates_equal_a_cell_by_cell_listing(dim):
    rng = np.random.default_rng(dim)
    obstacles = [Sphere(center=rng.uniform(-0.5, 0.5, dim), radius=float(rng.uniform(0.02, 0.1))) for _ in range(12)]
    arrays = ObstacleArrays(obstacles)
    grid = ObstacleGrid(arrays, 0.05)
    flat = rng.uniform(-0.9, 0.9, (3000, dim))   # a part of them outside the grid
    i, o = grid.candidates(flat)
    got = set(zip(i.tolist(), o.tolist()))
    assert len(got) == len(i)   # no pair twice
    assert got == _brute_candidates(grid, flat)
    assert np.all(np.diff(i) >= 0)   # point-major
    # and the broad phase built on it keeps every pair nearer than `within` (exact distances of all pairs)
    within = 0.05
    P, O = len(flat), len(arrays)
    sd = pair_distances(arrays, np.repeat(flat, O, axis=0), np.tile(np.arange(O), P), gradient=False)[0].reshape(P, O)
    near = set(zip(*np.nonzero(sd < within)))
    found = set(zip(*(a.tolist() for a in near_pairs(arrays, flat, within))))
    assert near and {(int(p), int(q)) for p, q in near} <= found


def test_swept_rows_with_exact_distances_within_the_margin_only_are_the_same_rows():
    from dbnimit.bench import _scenes as scenes
    from dbnimit.factors import swept_obstacle as sw
    from dbnimit.inference.adapter import from_skill
    from dbnimit.inference.seeds import fused_seed

    show = scenes.u_shape_scene(steps=20)
    base = from_skill(show.learn(), show.scene)
    p = from_skill(show.learn(), show.scene, settings=base.settings.with_(factors=("swept_obstacle",)))
    Q = fused_seed(p) + 0.05 * np.random.default_rng(0).standard_normal((p.L, p.n))
    fast = p.residual_blocks(Q, sparse=True)
    original = sw.closest_approach

    def every_clearance_exact(*args, exact_below=None, **kwargs):
        return original(*args, **kwargs)   # the judge's bound (obstacle.exact_clearance) for every pair

    sw.closest_approach = every_clearance_exact
    try:
        full = p.residual_blocks(Q, sparse=True)
    finally:
        sw.closest_approach = original
    assert np.count_nonzero(fast.rp) > 0
    np.testing.assert_array_equal(fast.rp, full.rp)
    for a, b in ((fast.Ja, full.Ja), (fast.Jb, full.Jb)):
        np.testing.assert_array_equal(a.dense(), b.dense())
