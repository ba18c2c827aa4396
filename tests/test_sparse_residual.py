"""The obstacle rows kept sparse end to end (:class:`SparseResidual` parts of a :class:`StackedResidual`) against dense
references: the sum of squares bit for bit numpy's sum of the dense rows (plans depend on its last bits), the stack's
per-group and per-slot sums against the dense array, and on a random scene of every shape the cost, gradient and NLL by
term against the hinge of every (configuration, sphere, obstacle) evaluated brute force (no broad phase)."""

from __future__ import annotations

import numpy as np
import pytest
from numpy.testing import assert_allclose

from dbnimit import geometry
from dbnimit.factors import SparseResidual
from dbnimit.inference.pairwise_sum import sparse_sum
from dbnimit.inference.problem import DENSE_SUM, StackedResidual


def _sparse_array(rng, shape, keep: float) -> np.ndarray:
    x = rng.standard_normal(shape) * np.exp(rng.uniform(-1, 1, shape))
    x[rng.random(shape) > keep] = 0.0
    return x


@pytest.mark.parametrize("shape", [(1, 5), (1, 8), (3, 45), (7, 129), (40, 333), (100, 6220), (99, 12400)])
def test_sparse_sum_is_numpys_sum_of_the_dense_array_bit_for_bit(shape):
    rng = np.random.default_rng(shape[1])
    for keep in (0.0005, 0.01, 0.3, 1.0) if np.prod(shape) < 100_000 else (0.0002, 0.003, 0.05):
        x = _sparse_array(rng, shape, keep) ** 2
        pos = np.flatnonzero(x)
        perm = rng.permutation(len(pos))   # any order
        assert sparse_sum(x.size, pos[perm], x.ravel()[pos[perm]]) == float(np.sum(x))
    assert sparse_sum(10, np.zeros(0, int), np.zeros(0)) == 0.0


def _stack(rng, K: int, widths: list[int]) -> tuple[StackedResidual, np.ndarray]:
    """A stack of dense and sparse parts (every second part sparse) and its dense array, built independently."""
    parts, dense = [], []
    for j, w in enumerate(widths):
        x = _sparse_array(rng, (K, w), 0.002 if j % 2 else 1.0)
        dense.append(x)
        if j % 2:
            k, row = np.nonzero(x)
            perm = rng.permutation(len(k))
            parts.append(SparseResidual(k[perm], row[perm], x[k, row][perm], (K, w)))
        else:
            parts.append(x)
    return StackedResidual.of(parts, K), np.concatenate(dense, axis=1)


@pytest.mark.parametrize("K, widths", [(6, [5, 40, 3]), (100, [12, 6200, 7, 900])])
def test_a_stacked_residual_sums_and_reads_as_its_dense_rows(K, widths):
    rng = np.random.default_rng(K)
    stack, dense = _stack(rng, K, widths)
    assert stack.shape == dense.shape and (K * dense.shape[1] > DENSE_SUM) == (K > 6)
    assert np.array_equal(stack.dense(), dense)
    # bit for bit numpy's sum of the dense rows, on stacks where a sum of the entries in another order differs
    other_order = 0
    for seed in range(8):
        s, d = _stack(np.random.default_rng([K, seed]), K, widths)
        assert s.sumsq() == float(np.sum(d ** 2))
        entries = np.concatenate([p.ravel() if isinstance(p, np.ndarray) else p.values for _, p in s.parts])
        other_order += float(np.sum(entries ** 2)) != float(np.sum(d ** 2))
    assert other_order > 0
    assert_allclose(stack.slot_sumsq(), np.sum(dense ** 2, axis=1), rtol=1e-13)
    width = dense.shape[1]
    for rows in (slice(0, width), slice(3, width, 5), slice(widths[0] + 1, widths[0] + widths[1], 7), slice(2, 4)):
        assert_allclose(stack.group_sumsq(rows), np.sum(dense[:, rows] ** 2, axis=1), rtol=1e-13, atol=0)
    off = widths[0]
    part = stack.parts[1][1]
    k = np.r_[part.slots[:5], [0, K - 1]]
    row = np.r_[part.rows[:5], [widths[1] - 1, 0]]
    assert_allclose(stack.at(off, widths[1], k, row), dense[k, off + row])
    changed = stack.with_values(off, widths[1], part.slots, part.rows, np.full(len(part.slots), 2.0))
    expected = dense.copy()
    expected[part.slots, off + part.rows] = 2.0
    assert np.array_equal(changed.dense(), expected) and isinstance(changed.parts[1][1], SparseResidual)
    assert np.array_equal(stack.dense(), dense)   # the original is left as it was


def _brute_hinges(arm, obstacles, Q, eps: float, sigma: float) -> tuple[np.ndarray, np.ndarray]:
    """Hinge rows (L, S, O) at the slices and (L−1, 2, S, O) at τ = 1/3, 2/3 of every interval, from every pair's
    exact signed distance (geometry.pair_distances on all pairs: no broad phase, no grid)."""
    radii, arrays, O = arm.sphere_radii, geometry.ObstacleArrays(obstacles), len(obstacles)

    def rows(X):
        centers = arm.centers(X)
        flat = centers.reshape(-1, 3)
        sd = geometry.pair_distances(arrays, np.repeat(flat, O, axis=0), np.tile(np.arange(O), len(flat)),
                                     gradient=False)[0]
        d = sd.reshape(centers.shape[:2] + (O,)) - radii[:, None]
        return np.maximum(0.0, eps - d) / sigma

    between = np.stack([rows((1 - tau) * Q[:-1] + tau * Q[1:]) for tau in (1 / 3, 2 / 3)], axis=1)
    return rows(Q), between


def test_sparse_rows_give_the_brute_force_cost_gradient_and_nll_by_term():
    from dbnimit.inference.batch import linearize
    from dbnimit.inference.nll import nll, nll_terms, residuals
    from dbnimit.inference.problem import make_problem
    from dbnimit.inference.settings import InferenceSettings
    from dbnimit.scene import Convex
    from tests.test_factors import ARM
    from tests.test_shapes import _clutter

    rng = np.random.default_rng(21)
    obstacles = [Convex(vertices=ob.vertices * 0.8 + [0.3, 0.0, 0.4]) if ob.kind == "convex" else
                 type(ob)(**{**ob.__dict__, "center": ob.center * 0.8 + [0.3, 0.0, 0.4]}) for ob in _clutter(rng, 30)]
    eps, sigma, L = 0.05, 0.02, 10
    settings = InferenceSettings(factors=("obstacle", "interpolated_obstacle"), obstacle_margin=eps,
                                 obstacle_sigma=sigma, obstacle_interpolation=2)
    p = make_problem(ARM, np.linspace(0, 1, L), obstacles=obstacles, settings=settings)
    Q = rng.uniform(-1.0, 1.0, (L, ARM.n))
    at, between = _brute_hinges(ARM, obstacles, Q, eps, sigma)
    assert np.count_nonzero(at) > 10 and np.count_nonzero(between) > 10   # rows active on and between the slices

    def cost(X) -> float:
        a, b = _brute_hinges(ARM, obstacles, X, eps, sigma)
        return 0.5 * (float(np.sum(a ** 2)) + float(np.sum(b ** 2)))

    lin = linearize(p, Q)
    assert isinstance(lin.rows.parts[0][1], SparseResidual) and isinstance(lin.pair_rows.parts[0][1], SparseResidual)
    assert lin.cost == pytest.approx(cost(Q), rel=1e-12)
    assert nll(p, Q) == pytest.approx(cost(Q), rel=1e-12)
    terms = nll_terms(p, Q)
    per = residuals(p, Q)
    for j, ob in enumerate(p.obstacles):
        assert terms[f"obstacle:{ob.label}"] == pytest.approx(0.5 * float(np.sum(at[..., j] ** 2)), rel=1e-12, abs=1e-15)
        assert terms[f"obstacle_between:{ob.label}"] == pytest.approx(0.5 * float(np.sum(between[..., j] ** 2)),
                                                                     rel=1e-12, abs=1e-15)
        assert_allclose(per[f"obstacle:{ob.label}"], np.linalg.norm(at[..., j], axis=1), rtol=1e-12, atol=1e-15)
        assert_allclose(per[f"obstacle_between:{ob.label}"][1:],
                        np.linalg.norm(between[..., j].reshape(L - 1, -1), axis=1), rtol=1e-12, atol=1e-15)
    # the gradient against central differences of the brute-force cost along random directions (the squared hinge
    # is C¹), and along each slice's coordinates of the slice with the most active rows
    h = 1e-6
    t = int(np.argmax(np.count_nonzero(at.reshape(L, -1), axis=1)))
    directions = [rng.standard_normal(Q.shape) for _ in range(4)]
    for i in range(ARM.n):
        directions.append(np.zeros_like(Q))
        directions[-1][t, i] = 1.0
    for V in directions:
        num = (cost(Q + h * V) - cost(Q - h * V)) / (2 * h)
        assert float(np.sum(lin.g * V)) == pytest.approx(num, rel=1e-5, abs=1e-6 * np.abs(lin.g).max())
    # and the dense rows and Jacobians (densified on request) give the same gradient
    dense = p.residual_blocks(Q)
    g = np.einsum("krn,kr->kn", dense.J, dense.r)
    g[:-1] += np.einsum("krn,kr->kn", dense.Ja, dense.rp)
    g[1:] += np.einsum("krn,kr->kn", dense.Jb, dense.rp)
    assert_allclose(lin.g, g, rtol=1e-12, atol=1e-12 * np.abs(g).max())
