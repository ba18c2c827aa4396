"""The interpolated obstacle rows from one hinge call over every τ (speed round 4) equal the per-τ evaluation,
dense and sparse, also when another pair term asks for extra fractions (upright_carry: τ = 0 and 1)."""

from __future__ import annotations

import numpy as np
import pytest
from numpy.testing import assert_array_equal

from dbnimit.factors import _terms
from dbnimit.inference.settings import DEFAULT_FACTORS, InferenceSettings
from dbnimit.inference.testing import straight_skill_problem
from dbnimit.scene import Sphere

L = 10


def _problem(factors, interpolation=2):
    settings = InferenceSettings(factors=factors, obstacle_interpolation=interpolation, obstacle_margin=0.2)
    from dbnimit.inference.problem import make_obstacle

    from dataclasses import replace

    p = replace(straight_skill_problem(L=L, settings=settings), grasp=np.r_[np.zeros(3), np.ones(5), np.zeros(2)])
    obstacles = [make_obstacle(Sphere(center=np.array([0.4, 0.0, 0.3]), radius=0.08), 3, "ball"),
                 make_obstacle(Sphere(center=np.array([0.3, 0.2, 0.45]), radius=0.05), 3, "cup")]
    return p.with_obstacles(obstacles)


def _blocks(p, Q, sparse, batched):
    original = _terms.PairContext.at_all
    if not batched:
        _terms.PairContext.at_all = lambda self, taus: None
    try:
        return p.residual_blocks(Q, sparse=sparse)
    finally:
        _terms.PairContext.at_all = original


def _dense(J):
    return J.dense() if hasattr(J, "dense") else np.asarray(J)


@pytest.mark.parametrize("factors", [tuple(DEFAULT_FACTORS), (*DEFAULT_FACTORS, "upright_carry")])
@pytest.mark.parametrize("sparse", [False, True])
@pytest.mark.parametrize("interpolation", [1, 3])
def test_batched_rows_equal_the_per_fraction_rows(factors, sparse, interpolation):
    p = _problem(factors, interpolation)
    rng = np.random.default_rng(5)
    Q = rng.uniform(-1.0, 1.0, (L, p.n))
    a, b = _blocks(p, Q, sparse, True), _blocks(p, Q, sparse, False)
    assert np.count_nonzero(b.rp) > 0  # some hinge rows are active, so the comparison means something
    assert_array_equal(a.rp, b.rp)
    for Ja, Jb in ((a.Ja, b.Ja), (a.Jb, b.Jb)):
        assert_array_equal(_dense(Ja), _dense(Jb))
