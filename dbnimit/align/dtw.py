"""Dynamic time warping with the thesis's conventions (§4.2.1) and its derivative variant (§4.2.2).

Type-I local steps with slope weighting (d): the accumulated cost is

    γ(i, j) = min{γ(i−1, j) + C(i, j), γ(i−1, j−1) + 2 C(i, j), γ(i, j−1) + C(i, j)},

starting from γ(0, 0) = 2 C(0, 0) (a diagonal step from the virtual origin), so every path's
weights sum to l_x + l_y and the distortion is γ(l_x−1, l_y−1) / (l_x + l_y). This is the
"symmetric2" step pattern; tslearn and dtaidistance implement the unweighted pattern (their
diagonal step costs C, not 2C), so dbnimit implements it in numpy. The row-wise accumulation is
vectorised: within a row, γ(i, j) = min(a_j, γ(i, j−1) + C(i, j)) with a_j the best of the two
steps from row i−1, a min-plus scan that ``np.minimum.accumulate`` solves over cumulative sums.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.spatial.distance import cdist

from ..errors import ConfigError, DataError

__all__ = [
    "DTWResult",
    "dtw",
    "ddtw",
    "ddtw_derivative",
    "ddtw_features",
    "cost_matrix",
    "wrapped_l1_cost",
    "band_limits",
    "accumulated_cost",
    "accumulated_cost_loop",
    "warping_path",
]


@dataclass(frozen=True)
class DTWResult:
    """A DTW alignment: ``path`` (K, 2) index pairs (i into x, j into y), from (0, 0) to (l_x−1, l_y−1)."""

    path: np.ndarray
    distance: float            # γ(l_x−1, l_y−1) / (l_x + l_y), the normalised distortion
    cost: np.ndarray           # (l_x, l_y) local cost matrix C
    accumulated: np.ndarray    # (l_x, l_y) accumulated cost γ (inf outside the band)


def _series(x: np.ndarray, name: str) -> np.ndarray:
    a = np.asarray(x, dtype=float)
    if a.ndim == 1:
        a = a[:, None]
    if a.ndim != 2 or a.shape[0] < 1:
        raise DataError(f"{name}: expected a time series of shape (T,) or (T, d), got {np.shape(x)}")
    if not np.all(np.isfinite(a)):
        raise DataError(f"{name}: expected finite values")
    return a


def wrapped_l1_cost(x: np.ndarray, y: np.ndarray) -> np.ndarray:
    """Local costs (l_x, l_y) between joint-angle series: 1-norm of angle differences wrapped to [−π, π) (§4.2.1)."""
    x, y = _series(x, "x"), _series(y, "y")
    diff = x[:, None, :] - y[None, :, :]
    return np.abs((diff + np.pi) % (2.0 * np.pi) - np.pi).sum(axis=-1)


def cost_matrix(x: np.ndarray, y: np.ndarray, metric: str = "euclidean") -> np.ndarray:
    """Local cost matrix C (l_x, l_y): "euclidean" (positions), "sqeuclidean" (DDTW) or "wrapped_l1" (angles)."""
    if metric == "wrapped_l1":
        return wrapped_l1_cost(x, y)
    if metric not in ("euclidean", "sqeuclidean"):
        raise ConfigError(f"metric: expected 'euclidean', 'sqeuclidean' or 'wrapped_l1', got {metric!r}")
    x, y = _series(x, "x"), _series(y, "y")
    if x.shape[1] != y.shape[1]:
        raise DataError(f"y: expected {x.shape[1]} dimensions like x, got {y.shape[1]}")
    return cdist(x, y, metric=metric)


def ddtw_derivative(x: np.ndarray) -> np.ndarray:
    """Derivative estimate of DDTW (§4.2.2): ẋ_i = ((x_i − x_{i−1}) + (x_{i+1} − x_{i−1})/2) / 2,
    the two border values copied from their neighbours; same shape as ``x``; fewer than 3 samples: zeros."""
    a = np.asarray(x, dtype=float)
    if a.ndim not in (1, 2):
        raise DataError(f"x: expected a time series of shape (T,) or (T, d), got {a.shape}")
    out = np.zeros_like(a)
    if a.shape[0] < 3:
        return out
    out[1:-1] = ((a[1:-1] - a[:-2]) + (a[2:] - a[:-2]) / 2.0) / 2.0
    out[0], out[-1] = out[1], out[-2]
    return out


def band_limits(lx: int, ly: int, band: float | None) -> tuple[np.ndarray, np.ndarray]:
    """Per row i, the first and last allowed column of a Sakoe–Chiba band (inclusive).

    ``band`` is a fraction of normalised time in (0, 1]: cell (i, j) is allowed when
    |i/(l_x−1) − j/(l_y−1)| ≤ r, r = max(band, 1/(min(l_x, l_y) − 1)). The band follows the
    diagonal of the (possibly rectangular) matrix, scales with the lengths (so one setting suits
    every level of the alignment tree), and is never narrower than one sample of the shorter
    series, so a path always exists. None (or 1) = no band.
    """
    if band is not None and (not np.isfinite(band) or not 0 < band <= 1):
        raise ConfigError(f"band: expected a Sakoe-Chiba half-width in (0, 1] of normalised time (or None), "
                          f"got {band!r}")
    if band is None or lx == 1 or ly == 1:
        return np.zeros(lx, dtype=int), np.full(lx, ly - 1, dtype=int)
    r = max(float(band), 1.0 / (min(lx, ly) - 1))
    centre = np.arange(lx) / (lx - 1)
    eps = 1e-9
    lo = np.clip(np.ceil((centre - r) * (ly - 1) - eps), 0, ly - 1).astype(int)
    hi = np.clip(np.floor((centre + r) * (ly - 1) + eps), 0, ly - 1).astype(int)
    return lo, hi


def accumulated_cost(C: np.ndarray, band: float | None = None) -> np.ndarray:
    """Accumulated cost γ (l_x, l_y) with slope weighting (d), vectorised over each row; inf outside the band."""
    C = np.asarray(C, dtype=float)
    lx, ly = C.shape
    lo, hi = band_limits(lx, ly, band)
    G = np.full((lx, ly), np.inf)
    # row 0: only horizontal steps after the diagonal start γ(0, 0) = 2 C(0, 0)
    c0 = C[0, : hi[0] + 1]
    G[0, : hi[0] + 1] = C[0, 0] + np.cumsum(c0)
    prev = G[0]
    for i in range(1, lx):
        a, b = lo[i], hi[i] + 1
        c = C[i, a:b]
        up = prev[a:b] + c                                         # from (i−1, j)
        diag = np.full(b - a, np.inf)
        if a == 0:
            diag[1:] = prev[a : b - 1] + 2.0 * c[1:]
        else:
            diag[:] = prev[a - 1 : b - 1] + 2.0 * c                # from (i−1, j−1)
        entry = np.minimum(up, diag)
        # horizontal steps: γ_j = min_k≤j (entry_k + S_j − S_k), S = running sum of c
        S = np.cumsum(c)
        row = S + np.minimum.accumulate(entry - S)
        G[i, a:b] = np.minimum(row, entry)
        prev = G[i]
    return G


def accumulated_cost_loop(C: np.ndarray, band: float | None = None) -> np.ndarray:
    """Reference γ by the plain double loop of the recurrence (for tests and the benchmark baseline)."""
    C = np.asarray(C, dtype=float)
    lx, ly = C.shape
    lo, hi = band_limits(lx, ly, band)
    G = np.full((lx, ly), np.inf)
    inf = float("inf")
    for i in range(lx):
        for j in range(int(lo[i]), int(hi[i]) + 1):
            c = float(C[i, j])
            if i == 0 and j == 0:
                G[i, j] = 2.0 * c
                continue
            up = G[i - 1, j] + c if i > 0 else inf
            left = G[i, j - 1] + c if j > 0 else inf
            diag = G[i - 1, j - 1] + 2.0 * c if i > 0 and j > 0 else inf
            G[i, j] = min(up, diag, left)
    return G


def warping_path(G: np.ndarray, C: np.ndarray) -> np.ndarray:
    """Optimal path (K, 2) by backtracking γ from the end; ties prefer the diagonal step."""
    lx, ly = G.shape
    if not np.isfinite(G[-1, -1]):
        raise DataError(f"DTW: no path through the band for lengths {lx} and {ly}; widen the band")
    i, j = lx - 1, ly - 1
    path = [(i, j)]
    while i > 0 or j > 0:
        c = C[i, j]
        candidates = (
            (G[i - 1, j - 1] + 2.0 * c) if i > 0 and j > 0 else np.inf,
            (G[i - 1, j] + c) if i > 0 else np.inf,
            (G[i, j - 1] + c) if j > 0 else np.inf,
        )
        step = int(np.argmin(candidates))
        if step == 0:
            i, j = i - 1, j - 1
        elif step == 1:
            i -= 1
        else:
            j -= 1
        path.append((i, j))
    return np.array(path[::-1], dtype=int)


def _align_costs(C: np.ndarray, band: float | None) -> DTWResult:
    G = accumulated_cost(C, band)
    path = warping_path(G, C)
    lx, ly = C.shape
    return DTWResult(path=path, distance=float(G[-1, -1] / (lx + ly)), cost=C, accumulated=G)


def dtw(x: np.ndarray, y: np.ndarray, metric: str = "euclidean", band: float | None = None) -> DTWResult:
    """DTW of series x (l_x, d) and y (l_y, d) with type-I steps and slope weighting (d) (§4.2.1).

    ``metric``: "euclidean" for positions, "wrapped_l1" for joint angles (wrap-around at ±π),
    "sqeuclidean"; ``band``: optional Sakoe–Chiba half-width in (0, 1] of normalised time
    (see :func:`band_limits`).
    """
    return _align_costs(cost_matrix(x, y, metric), band)


def ddtw_features(x: np.ndarray, normalize: bool = True) -> np.ndarray:
    """DDTW features of x (T, d): :func:`ddtw_derivative` per sample, times (T − 1) if ``normalize``.

    Normalised, it is the derivative with respect to normalised time s = i / (T − 1): two
    demonstrations of one motion at different overall speeds (different lengths at one sampling
    rate) then have equal features, which per-sample derivatives (``normalize=False``, the
    thesis's literal estimate) compare as different velocities. For equal lengths both choices
    give the same path (the costs differ by a constant factor).
    """
    a = _series(x, "x")
    d = ddtw_derivative(a)
    return d * (a.shape[0] - 1) if normalize and a.shape[0] > 1 else d


def ddtw(x: np.ndarray, y: np.ndarray, band: float | None = None, normalize: bool = True) -> DTWResult:
    """Derivative DTW (§4.2.2): DTW on derivative estimates with cost (ẋ − ẏ)² (squared Euclidean);
    ``normalize`` as in :func:`ddtw_features`."""
    return _align_costs(cost_matrix(ddtw_features(x, normalize), ddtw_features(y, normalize), "sqeuclidean"), band)
