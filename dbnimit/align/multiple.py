"""Multiple alignment of n demonstrations by pairwise DTW/DDTW combined in a binary tree (thesis §4.2.3).

Leaves are the demonstrations in order; each level aligns neighbours (0, 1), (2, 3), … and
averages every aligned pair into a new series along its warping path (an odd last node moves up
unchanged), until one series is left. Every demonstration keeps the map from the steps of the
final common axis to its own sample indices; :func:`align_demonstrations` resamples each demo
along that map onto one time axis.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Sequence

import numpy as np

from ..demonstration import Demonstration, wrap_angle
from ..errors import ConfigError, DataError
from .dtw import accumulated_cost, band_limits, cost_matrix, ddtw_features, warping_path

__all__ = ["MultipleAlignment", "multiple_alignment", "align_demonstrations", "signal_series"]

_METHODS = ("dtw", "ddtw")


@dataclass(frozen=True)
class MultipleAlignment:
    """Result of the tree alignment: ``index_maps[i]`` (L,) maps common step k to a sample of demo i."""

    index_maps: list[np.ndarray]
    length: int                      # L, the length of the common axis
    distances: list[float]           # normalised distortion of each pairwise alignment, bottom-up


@dataclass
class _Node:
    series: list[np.ndarray]         # one (L_node, k) array per signal
    members: list[tuple[int, np.ndarray]]


def signal_series(demo: Demonstration, signals: Sequence[str]) -> list[tuple[np.ndarray, bool]]:
    """The series (T, k) that drive the alignment and whether each is an angle (joints).

    A signal is "effector" (effector position), "joints", or an object name ("mug" or
    "objects/mug", its position).
    """
    if isinstance(signals, str) or not signals:
        raise ConfigError(f"signals: expected a non-empty sequence of signal names, got {signals!r}")
    out = []
    for s in signals:
        name = s[len("objects/"):] if isinstance(s, str) and s.startswith("objects/") else s
        if s == "effector":
            out.append((np.asarray(demo.effector.position), False))
        elif s == "joints":
            if demo.joints is None:
                raise DataError(f"{demo.name}: joints: signal 'joints' asked for alignment, the demo has none")
            out.append((np.asarray(demo.joints), True))
        elif isinstance(name, str) and name in demo.objects:
            out.append((np.asarray(demo.objects[name].position), False))
        else:
            raise ConfigError(f"signals: {s!r} is not 'effector', 'joints' or an object of {demo.name} "
                              f"(objects: {sorted(demo.objects)})")
    return out


def _leaf_features(series: list[tuple[np.ndarray, bool]], method: str) -> list[np.ndarray]:
    """Per signal, what the alignment compares: the values (DTW) or their DDTW derivative features
    (joint angles unwrapped first so a step across ±pi is a small derivative)."""
    if method == "dtw":
        return [arr for arr, _ in series]
    return [ddtw_features(np.unwrap(arr, axis=0) if angle else arr) for arr, angle in series]


def _pair_cost(x: list[np.ndarray], y: list[np.ndarray], kinds: list[str]) -> np.ndarray:
    """Local cost matrix summed over signals: Euclidean (positions), wrapped 1-norm (angles) or
    squared Euclidean (DDTW derivative features)."""
    total = None
    for a, b, kind in zip(x, y, kinds):
        C = cost_matrix(a, b, kind)
        total = C if total is None else total + C
    return total


def _merge(a: _Node, b: _Node, kinds: list[str], band: float | None) -> tuple[_Node, float]:
    """Align two nodes and average them along the path into the parent node (§4.2.3)."""
    C = _pair_cost(a.series, b.series, kinds)
    G = accumulated_cost(C, band)
    path = warping_path(G, C)
    ia, ib = path[:, 0], path[:, 1]
    series = []
    for sa, sb, kind in zip(a.series, b.series, kinds):
        xa, xb = sa[ia], sb[ib]
        series.append(xa + wrap_angle(xb - xa) / 2.0 if kind == "wrapped_l1" else (xa + xb) / 2.0)
    members = [(i, m[ia]) for i, m in a.members] + [(i, m[ib]) for i, m in b.members]
    return _Node(series, members), float(G[-1, -1] / sum(C.shape))


def _check_demos(demos: Sequence[Demonstration]) -> None:
    if not demos:
        raise DataError("demos: expected at least one demonstration, got none")
    for d in demos:
        if not isinstance(d, Demonstration):
            raise DataError(f"demos: expected Demonstration objects, got {type(d).__name__}")
    dims = {d.dim for d in demos}
    if len(dims) > 1:
        raise DataError(f"demos: expected one spatial dimension, got {sorted(dims)} "
                        f"({', '.join(f'{d.name}: {d.dim}' for d in demos)})")


def multiple_alignment(demos: Sequence[Demonstration], method: str = "dtw", signals: Sequence[str] = ("effector",),
                       band: float | None = None) -> MultipleAlignment:
    """Tree of pairwise alignments of ``demos`` (§4.2.3): the index map of every demo onto one common axis."""
    if method not in _METHODS:
        raise ConfigError(f"method: expected one of {_METHODS}, got {method!r}")
    _check_demos(demos)
    band_limits(2, 2, band)                     # validates band even when there is nothing to merge
    per_demo = [signal_series(d, signals) for d in demos]
    kinds = ["sqeuclidean" if method == "ddtw" else "wrapped_l1" if angle else "euclidean" for _, angle in per_demo[0]]
    for d, s in zip(demos, per_demo):
        for (arr, _), (ref, _), name in zip(s, per_demo[0], signals):
            if arr.shape[1] != ref.shape[1]:
                raise DataError(f"{d.name}: {name}: expected {ref.shape[1]} columns like {demos[0].name}, "
                                f"got {arr.shape[1]}")
    nodes = [_Node(_leaf_features(s, method), [(i, np.arange(d.length))]) for i, (d, s) in enumerate(zip(demos, per_demo))]
    distances: list[float] = []
    while len(nodes) > 1:
        merged = []
        for k in range(0, len(nodes) - 1, 2):
            node, dist = _merge(nodes[k], nodes[k + 1], kinds, band)
            merged.append(node)
            distances.append(dist)
        if len(nodes) % 2:
            merged.append(nodes[-1])
        nodes = merged
    (root,) = nodes
    maps = dict(root.members)
    length = int(root.series[0].shape[0])
    return MultipleAlignment(index_maps=[maps[i] for i in range(len(demos))], length=length, distances=distances)


def align_demonstrations(demos: Sequence[Demonstration], method: str = "dtw", signals: Sequence[str] = ("effector",),
                         band: float | None = None, length: int | None = None) -> list[Demonstration]:
    """All ``demos`` resampled onto one common time axis of equal length by tree alignment (§4.2.3).

    The common axis has L steps (L = length of the root series, or ``length`` if given) and
    timestamps t_k = D̄ · k / (L − 1), D̄ the mean demo duration, so ``aligned.t / aligned.t[-1]``
    is the normalised time in [0, 1]. Demo i at step k is demo i evaluated at its own time
    t_i[m_i(k)], m_i its index map; with ``length`` the map is interpolated linearly in k.
    """
    result = multiple_alignment(demos, method=method, signals=signals, band=band)
    L = result.length if length is None else int(length)
    if L < 2:
        raise ConfigError(f"length: expected at least 2 steps, got {length!r}")
    mean_duration = float(np.mean([d.duration for d in demos]))
    t_common = mean_duration * np.linspace(0.0, 1.0, L)
    steps = np.linspace(0.0, result.length - 1, L)
    aligned = []
    for d, m in zip(demos, result.index_maps):
        source = d.t[m]
        at = source if length is None else np.interp(steps, np.arange(result.length), source)
        metadata = dict(d.metadata)
        metadata["alignment"] = {"method": method, "signals": list(signals), "band": band,
                                 "source_duration": d.duration, "source_start": float(d.t[0])}
        aligned.append(_with_metadata(d.resample(t_common, at=at), metadata))
    return aligned


def _with_metadata(d: Demonstration, metadata: dict) -> Demonstration:
    return Demonstration(d.t, effector=d.effector, objects=dict(d.objects), joints=d.joints, grasp=d.grasp,
                         name=d.name, metadata=metadata)
