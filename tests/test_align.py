"""DTW/DDTW with slope weighting (d), the Sakoe–Chiba band, and the multiple alignment of demonstrations."""

from __future__ import annotations

import numpy as np
import pytest
from numpy.testing import assert_allclose, assert_array_equal

from dbnimit import Demonstration, Trajectory
from dbnimit import align
from dbnimit.align.plot import plot_alignment
from dbnimit.errors import ConfigError, DataError


def curve(s: np.ndarray) -> np.ndarray:
    """A 3-D curve without flat stretches, parameterised by s in [0, 1]."""
    return np.c_[np.sin(3.0 * s), np.cos(5.0 * s), 2.0 * s + 0.3 * np.sin(9.0 * s)]


# -------------------------------------------------------------------------------- hand-checked DTW
def test_three_by_three_by_hand():
    # C = |x_i - y_j| = [[0, 2, 2], [1, 1, 1], [2, 0, 0]]
    # γ = [[0, 2, 4], [1, 2, 3], [3, 1, 1]]  (γ(0,0) = 2C(0,0), diagonal steps add 2C)
    x, y = np.array([0.0, 1.0, 2.0]), np.array([0.0, 2.0, 2.0])
    res = align.dtw(x, y)
    assert_array_equal(res.cost, [[0, 2, 2], [1, 1, 1], [2, 0, 0]])
    assert_array_equal(res.accumulated, [[0, 2, 4], [1, 2, 3], [3, 1, 1]])
    assert_array_equal(res.path, [[0, 0], [1, 0], [2, 1], [2, 2]])
    assert res.distance == pytest.approx(1.0 / 6.0)                 # normalised by l_x + l_y


def test_diagonal_step_costs_twice():
    # unweighted DTW would take the diagonal (1 + 3 = 4); with weight 2 it costs 2 + 6 = 8,
    # more than going round the side (2 + 1 + 3 = 6)
    C = np.array([[1.0, 1.0], [1.5, 3.0]])
    G = align.accumulated_cost(C)
    assert_array_equal(G, [[2, 3], [3.5, 6]])
    assert_array_equal(align.warping_path(G, C), [[0, 0], [0, 1], [1, 1]])


def test_ddtw_derivative_by_hand():
    x = np.array([0.0, 1.0, 4.0, 9.0, 16.0])
    assert_allclose(align.ddtw_derivative(x), [1.5, 1.5, 3.5, 5.5, 5.5])
    two_d = align.ddtw_derivative(np.c_[x, -2 * x])
    assert_allclose(two_d[:, 1], -2 * two_d[:, 0])
    assert_array_equal(align.ddtw_derivative(np.array([1.0, 2.0])), [0.0, 0.0])


def test_wrapped_l1_cost():
    C = align.wrapped_l1_cost(np.array([[3.1, 0.0]]), np.array([[-3.1, 0.5], [3.0, -0.5]]))
    assert_allclose(C, [[2 * np.pi - 6.2 + 0.5, 0.1 + 0.5]])
    assert_allclose(align.cost_matrix(np.array([[np.pi - 0.01]]), np.array([[-np.pi + 0.01]]), "wrapped_l1"), [[0.02]])


# ------------------------------------------------------------------------- vectorised == reference
@pytest.mark.parametrize("shape, band", [((37, 52), None), ((61, 23), None), ((40, 40), 0.08), ((70, 25), 0.06),
                                         ((30, 30), 0.001), ((1, 9), None), ((9, 1), 0.25)])
def test_vectorised_equals_double_loop(shape, band):
    rng = np.random.default_rng(sum(shape))
    C = rng.random(shape)
    G = align.accumulated_cost(C, band)
    R = align.accumulated_cost_loop(C, band)
    assert_array_equal(np.isinf(G), np.isinf(R))
    finite = np.isfinite(R)
    assert_allclose(G[finite], R[finite], rtol=1e-12)
    assert_array_equal(align.warping_path(G, C), align.warping_path(R, C))


def test_band_is_respected():
    rng = np.random.default_rng(3)
    x, y = rng.normal(size=(80, 2)), rng.normal(size=(50, 2))
    free = align.dtw(x, y)
    banded = align.dtw(x, y, band=0.05)
    i, j = banded.path.T
    assert np.abs(i / 79 - j / 49).max() <= 0.05 + 1e-9
    assert np.abs(free.path[:, 0] / 79 - free.path[:, 1] / 49).max() > 0.05   # the band did constrain
    assert banded.distance >= free.distance
    lo, hi = align.band_limits(80, 50, 0.05)
    outside = (np.arange(50)[None, :] < lo[:, None]) | (np.arange(50)[None, :] > hi[:, None])
    assert outside.sum() > 0.8 * 80 * 50 and np.all(np.isinf(banded.accumulated[outside]))
    # a band narrower than one sample of the shorter series is widened to one sample: still a path
    lo, hi = align.band_limits(10, 100, 1e-6)
    assert np.all(lo[1:] <= hi[:-1] + 1) and hi[-1] == 99
    for bad in (0.0, 1.5, float("nan")):
        with pytest.raises(ConfigError, match="band"):
            align.dtw(x, y, band=bad)


# ---------------------------------------------------------------------------------- known warps
def warp(u: np.ndarray) -> np.ndarray:
    """A monotone warp of [0, 1] onto itself (w(0) = 0, w(1) = 1), non-linear throughout."""
    return 0.5 * (u ** 2 + np.sin(0.5 * np.pi * u) ** 2)


@pytest.mark.parametrize("method, strength", [("dtw", 1.0), ("ddtw", 0.15)])
def test_known_warp_is_recovered(method, strength):
    lx, ly = 200, 150
    s = np.linspace(0, 1, lx)
    u = np.linspace(0, 1, ly)
    w = (1 - strength) * u + strength * warp(u)     # DDTW: a milder warp (it compares speeds)
    x, y = curve(s), curve(w)
    res = align.dtw(x, y) if method == "dtw" else align.ddtw(x, y)
    i, j = res.path.T
    expected_i = w[j] * (lx - 1)
    # every path cell lies within two samples of the true warp (one-to-many runs included)
    assert np.abs(i - expected_i).max() <= 2.5
    assert_array_equal(res.path[0], [0, 0])
    assert_array_equal(res.path[-1], [lx - 1, ly - 1])
    assert np.all(np.diff(res.path, axis=0) >= 0) and np.all(np.diff(res.path, axis=0).sum(1) >= 1)


# ---------------------------------------------------------------------------- multiple alignment
def warped_demos(n: int = 5, seed: int = 0, strength: float = 0.9) -> list[Demonstration]:
    """Copies of one motion, each under its own monotone warp s(u) = u + strength·sin(πu)·r/π
    (speed 1 ± strength), of different lengths and durations."""
    rng = np.random.default_rng(seed)
    demos = []
    for k in range(n):
        T = int(rng.integers(90, 140))
        duration = rng.uniform(2.0, 4.0)
        u = np.linspace(0, 1, T)
        s = u + strength * np.sin(np.pi * u) * rng.uniform(-1, 1) / np.pi
        demos.append(Demonstration(
            1.0 + duration * u,
            effector=Trajectory(curve(s)),
            objects={"mug": Trajectory(curve(s) + [0.0, 0.0, 1.0]), "table": Trajectory(np.array([0.0, 0.0, -1.0]))},
            joints=((3.0 + 1.0 * np.c_[s, -s]) + np.pi) % (2 * np.pi) - np.pi,    # crosses ±pi
            grasp=(s > 0.5).astype(float),
            name=f"demo_{k:02d}",
        ))
    return demos


def _deviation(demos: list[Demonstration]) -> np.ndarray:
    """Per step, the largest distance of a demo's effector from the mean over demos."""
    P = np.stack([d.effector.position for d in demos])
    return np.linalg.norm(P - P.mean(0), axis=-1).max(0)


def _spread(demos: list[Demonstration]) -> float:
    return float(_deviation(demos).max())


@pytest.mark.parametrize("signals", [("effector",), ("joints",), ("objects/mug", "effector")])
def test_time_warped_copies_agree_after_dtw_alignment(signals):
    demos = warped_demos()
    aligned = align.align_demonstrations(demos, method="dtw", signals=signals)
    L = aligned[0].length
    assert all(d.length == L for d in aligned) and L >= max(d.length for d in demos)
    mean_duration = np.mean([d.duration for d in demos])
    for d in aligned:
        assert_allclose(d.t, mean_duration * np.linspace(0, 1, L))
        assert d.metadata["alignment"]["signals"] == list(signals)
    linear = [d.resample(d.t[0] + d.duration * np.linspace(0, 1, 200)) for d in demos]
    assert _spread(linear) > 0.5
    assert _spread(aligned) < 0.1 * _spread(linear)
    G = np.stack([d.grasp for d in aligned])
    assert np.mean(G != G[0]) < 0.03                                # grasp switches line up too
    for a, d in zip(aligned, demos):                                # first and last samples are kept
        assert_array_equal(a.effector.position[[0, -1]], d.effector.position[[0, -1]])
        assert_array_equal(a.objects["table"].position[0], [0.0, 0.0, -1.0])


def test_ddtw_alignment_of_mildly_warped_copies():
    # DDTW compares derivatives, so it tolerates speed changes less than DTW does: mild warps
    demos = warped_demos(n=6, strength=0.3)
    linear = [d.resample(d.t[0] + d.duration * np.linspace(0, 1, 200)) for d in demos]
    aligned = align.align_demonstrations(demos, method="ddtw")
    assert np.median(_deviation(aligned)) < 0.5 * np.median(_deviation(linear))
    pair = align.align_demonstrations(demos[:2], method="ddtw")
    assert np.median(_deviation(pair)) < 0.3 * np.median(_deviation(linear[:2]))


def test_alignment_with_fixed_length_and_band():
    demos = warped_demos(n=4, seed=1)
    aligned = align.align_demonstrations(demos, band=0.2, length=100)
    assert [d.length for d in aligned] == [100] * 4
    assert _spread(aligned) < 0.1


def test_tree_index_maps_are_monotone_and_complete():
    demos = warped_demos(n=5, seed=2)
    res = align.multiple_alignment(demos)
    assert len(res.index_maps) == 5 and len(res.distances) == 4    # 5 leaves: 2 + 1 + 1 merges
    for m, d in zip(res.index_maps, demos):
        assert m.shape == (res.length,) and m[0] == 0 and m[-1] == d.length - 1
        assert np.all(np.diff(m) >= 0) and np.all(np.diff(m) <= 1)   # every sample visited


def test_single_demo_and_errors():
    (d,) = warped_demos(n=1)
    (a,) = align.align_demonstrations([d])
    assert_array_equal(a.effector.position, d.effector.position)
    with pytest.raises(DataError, match="at least one"):
        align.align_demonstrations([])
    with pytest.raises(ConfigError, match="method"):
        align.align_demonstrations([d], method="fastdtw")
    with pytest.raises(ConfigError, match="'cup' is not"):
        align.align_demonstrations([d], signals=("cup",))
    flat = Demonstration(np.arange(5.0), effector=Trajectory(np.zeros((5, 2))), name="flat")
    with pytest.raises(DataError, match="one spatial dimension"):
        align.align_demonstrations([d, flat])
    with pytest.raises(DataError, match="flat: joints"):
        align.align_demonstrations([flat], signals=("joints",))


def test_plot_alignment_writes_png(tmp_path):
    x, y = curve(np.linspace(0, 1, 40)), curve(warp(np.linspace(0, 1, 30)))
    res = align.dtw(x, y)
    out = plot_alignment(x, y, res.path, tmp_path / "fig" / "dtw.png", title="DTW")
    data = out.read_bytes()
    assert data[:8] == b"\x89PNG\r\n\x1a\n" and len(data) > 10_000
    with pytest.raises(DataError, match="path"):
        plot_alignment(x, y, res.path + 100, tmp_path / "bad.png")
