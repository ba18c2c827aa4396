"""Learning as demonstrations arrive (thesis §7.2): a skill's sufficient statistics, updated one demonstration at a time.

Every constraint of a skill is a kernel regression over all samples of all demonstrations
(:mod:`.regression`), and a kernel regression is a ratio of kernel-weighted sums at the L query times:
Σ w, Σ w y, Σ w y² (Nadaraya–Watson), plus Σ w Δt, Σ w Δt², Σ w Δt y for the local-linear line, and
Σ w y yᵀ for the relations' joint covariance. Those sums add over demonstrations, so
:func:`update` adds the new demonstration's and divides again: the means and variances equal a full
re-learn's to rounding (tests/test_incremental.py). Angles (joints, 2-D rotations) keep Σ w sin, Σ w cos
and the residual moments around a fixed reference mean, shifted to the new mean (exact while no sample
crosses the antipode of its mean); 3-D rotations keep Σ w q qᵀ (the chordal mean is its principal
eigenvector) and the tangent moments around the reference, shifted to first order (the tangent
mean moves by log(R̄_new⁻¹ R̄_ref); not exact, differences of the order of the mean's change × the
spread). With an alignment method the new demonstration is aligned by DTW to the mean of the aligned
demonstrations (kept as a running sum), not by rebuilding the alignment tree: that part differs from a
re-learn, which would re-align every demonstration. The trajectory model (:mod:`.trajectory`) is
refitted from what the statistics keep of each demonstration (its path on the skill's time axis and
its scene's frames: L·d + a few numbers), never from the demonstrations themselves.
"""

from __future__ import annotations

import json
from dataclasses import dataclass, field, fields
from typing import Any

import numpy as np
from scipy.spatial.transform import Rotation

from ..demonstration import Demonstration, wrap_angle
from ..errors import DataError
from .regression import kernel_weights

__all__ = ["kernel_terms", "Moments", "AngleMoments", "RotationMoments", "SkillStatistics", "STATISTICS_VERSION"]

STATISTICS_VERSION = 1


def kernel_terms(t_query: np.ndarray, t_samples: np.ndarray, bandwidth: float) -> tuple[np.ndarray, np.ndarray]:
    """Kernel weights (L, n) of samples at the query times and the time differences t_n − t'_l (L, n)."""
    t_query, t_samples = np.asarray(t_query, float).reshape(-1), np.asarray(t_samples, float).reshape(-1)
    return kernel_weights(t_query, t_samples, bandwidth), t_samples[None, :] - t_query[:, None]


def _arrays(obj, prefix: str) -> dict[str, np.ndarray]:
    return {f"{prefix}/{f.name}": np.asarray(getattr(obj, f.name)) for f in fields(obj) if f.name != "method"}


def _from(cls, arrays: dict[str, np.ndarray], prefix: str, **extra):
    values = {}
    for f in fields(cls):
        if f.name == "method":
            continue
        key = f"{prefix}/{f.name}"
        if key not in arrays or arrays[key].dtype.kind not in "fiu":
            raise DataError(f"{key}: expected a numeric array (the skill's statistics for learn --update)")
        values[f.name] = arrays[key].astype(float)
    return cls(**values, **extra)


@dataclass(eq=False)
class Moments:
    """Kernel-weighted sums of a signal (n, d) at L query times: Σw·valid ``s0``, Σw y ``t0``, Σw y² ``q`` (L, d),
    for ``method`` "ll" also Σw Δt ``s1``, Σw Δt² ``s2``, Σw Δt y ``t1``; with ``cross`` Σw y yᵀ (L, d, d). Values
    enter as y − ``shift`` (fixed at the first demonstrations, for precision)."""

    method: str
    shift: np.ndarray
    s0: np.ndarray
    t0: np.ndarray
    q: np.ndarray
    s1: np.ndarray
    s2: np.ndarray
    t1: np.ndarray
    cross: np.ndarray

    @classmethod
    def empty(cls, method: str, L: int, shift: np.ndarray, cross: bool = False) -> "Moments":
        d = len(shift)
        z = np.zeros((L, d))
        return cls(method, np.asarray(shift, float), z.copy(), z.copy(), z.copy(), z.copy(), z.copy(), z.copy(),
                   np.zeros((L, d, d) if cross else (0, d, d)))

    def add(self, W: np.ndarray, dt: np.ndarray, values: np.ndarray) -> None:
        """Add the samples ``values`` (n, d) of one demonstration: ``W`` (L, n) their kernel weights at the query
        times, ``dt`` (L, n) their times minus the query times (:func:`kernel_terms`)."""
        valid = np.isfinite(values)
        y = np.where(valid, values - self.shift, 0.0)
        v = valid.astype(float)
        self.s0 += W @ v
        self.t0 += W @ y
        self.q += W @ (y * y)
        if self.method == "ll":
            Wd = W * dt
            self.s1 += Wd @ v
            self.s2 += (Wd * dt) @ v
            self.t1 += Wd @ y
        if self.cross.shape[0]:
            keep = np.all(valid, axis=1)
            self.cross += np.einsum("ln,ni,nj->lij", W[:, keep], y[keep], y[keep])

    def _line(self) -> tuple[np.ndarray, np.ndarray]:
        """Intercept a and slope b (L, d) of the local fits (as :func:`.regression._local_fits`)."""
        safe0 = np.where(self.s0 > 0, self.s0, 1.0)
        if self.method != "ll":
            return self.t0 / safe0, np.zeros_like(self.t0)
        det = self.s0 * self.s2 - self.s1 * self.s1
        line = (self.s0 > 0) & (det > 1e-10 * np.maximum(self.s0 * self.s2, np.finfo(float).tiny))
        safe = np.where(line, det, 1.0)
        a = np.where(line, (self.s2 * self.t0 - self.s1 * self.t1) / safe, self.t0 / safe0)
        b = np.where(line, (self.s0 * self.t1 - self.s1 * self.t0) / safe, 0.0)
        return a, b

    def mean_var(self, floor: float | np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Mean and variance (L, d) as the kernel regression gives them (no weight: mean 0, variance inf)."""
        a, b = self._line()
        has = self.s0 > 0
        ss = (self.q - 2 * a * self.t0 - 2 * b * self.t1 + a * a * self.s0 + 2 * a * b * self.s1 + b * b * self.s2)
        var = np.maximum(ss / np.where(has, self.s0, 1.0), 0.0)
        var = np.maximum(var, np.broadcast_to(np.asarray(floor, dtype=float), var.shape))
        return np.where(has, a + self.shift, 0.0), np.where(has, var, np.inf)

    def covariance(self, floor: float, shrinkage: float) -> np.ndarray:
        """The joint covariance (L, d, d) around the local fits (as :func:`.regression.joint_covariance`)."""
        a, b = self._line()
        w = self.s0[:, 0]
        has = w > 0
        s1, s2 = self.s1[:, 0], self.s2[:, 0]
        outer = lambda u, v: np.einsum("li,lj->lij", u, v)  # noqa: E731
        ss = (self.cross - outer(a, self.t0) - outer(self.t0, a) - outer(b, self.t1) - outer(self.t1, b)
              + w[:, None, None] * outer(a, a) + s1[:, None, None] * (outer(a, b) + outer(b, a))
              + s2[:, None, None] * outer(b, b))
        cov = ss / np.where(has, w, 1.0)[:, None, None]
        L, d = a.shape
        diag = np.maximum(np.einsum("lii->li", cov), floor)
        cov = cov * (1.0 - shrinkage)
        idx = np.arange(d)
        cov[:, idx, idx] = diag
        cov[~has] = np.diag(np.full(d, np.inf))
        return cov


@dataclass(eq=False)
class AngleMoments:
    """Circular sums of angles (n, k) at L query times: Σw sin ``sin``, Σw cos ``cos`` (L, k), Σw ``s0`` (L, 1) and
    the residual moments ``m1``, ``m2`` (L, k) of wrap(θ − ``ref``) around a fixed reference mean ``ref`` (L, k)."""

    ref: np.ndarray
    sin: np.ndarray
    cos: np.ndarray
    s0: np.ndarray
    m1: np.ndarray
    m2: np.ndarray

    @classmethod
    def empty(cls, ref: np.ndarray) -> "AngleMoments":
        z = np.zeros_like(ref, dtype=float)
        return cls(np.asarray(ref, float), z.copy(), z.copy(), np.zeros((len(ref), 1)), z.copy(), z.copy())

    def add(self, W: np.ndarray, angles: np.ndarray) -> None:
        """Add one demonstration's angles (n, k) with kernel weights ``W`` (L, n)."""
        angles = np.asarray(angles, float).reshape(W.shape[1], -1)
        self.sin += W @ np.sin(angles)
        self.cos += W @ np.cos(angles)
        self.s0 += W.sum(axis=1, keepdims=True)
        r = wrap_angle(angles[None] - self.ref[:, None, :])                      # (L, n, k)
        self.m1 += np.einsum("ln,lnk->lk", W, r)
        self.m2 += np.einsum("ln,lnk->lk", W, r * r)

    def regression(self, floor: float, centred: bool) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Circular mean μ, residual mean and variance (L, k), as :func:`.joints.circular_regression`."""
        has = self.s0[:, 0] > 0
        mu = np.arctan2(self.sin, self.cos)
        delta = wrap_angle(mu - self.ref)
        safe = np.where(has, self.s0[:, 0], 1.0)[:, None]
        r_mean = (self.m1 - delta * self.s0) / safe
        r2 = (self.m2 - 2 * delta * self.m1 + delta * delta * self.s0) / safe
        var = np.maximum(r2 - r_mean ** 2, 0.0) if centred else np.maximum(r2, 0.0)
        var = np.maximum(var, floor)
        return (np.where(has[:, None], mu, 0.0), np.where(has[:, None], r_mean, 0.0),
                np.where(has[:, None], var, np.inf))


@dataclass(eq=False)
class RotationMoments:
    """3-D relative rotations at L query times: Σw q qᵀ ``outer`` (L, 4, 4), Σw ``s0`` (L, 1), and the tangent
    moments ``m1``, ``m2`` (L, 3) of log(R_ref⁻¹ R) around a fixed reference ``ref`` (L, 4) xyzw."""

    ref: np.ndarray
    outer: np.ndarray
    s0: np.ndarray
    m1: np.ndarray
    m2: np.ndarray

    @classmethod
    def empty(cls, ref: np.ndarray) -> "RotationMoments":
        L = len(ref)
        return cls(np.asarray(ref, float), np.zeros((L, 4, 4)), np.zeros((L, 1)), np.zeros((L, 3)), np.zeros((L, 3)))

    def add(self, W: np.ndarray, rotations: Rotation) -> None:
        """Add one demonstration's rotations (n,) with kernel weights ``W`` (L, n)."""
        q = rotations.as_quat()
        self.outer += np.einsum("ln,ni,nj->lij", W, q, q)
        self.s0 += W.sum(axis=1, keepdims=True)
        for l in np.flatnonzero(W.sum(axis=1) > 0):
            band = np.flatnonzero(W[l] > 0)
            r = (Rotation.from_quat(self.ref[l]).inv() * rotations[band]).as_rotvec()
            self.m1[l] += W[l, band] @ r
            self.m2[l] += W[l, band] @ (r * r)

    def regression(self, floor: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Mean rotation (L, 4) xyzw, tangent mean and variance (L, 3) (first order around the reference)."""
        has = self.s0[:, 0] > 0
        _, vecs = np.linalg.eigh(self.outer)
        rot_mean = np.where(has[:, None], vecs[:, :, -1], [0.0, 0.0, 0.0, 1.0])
        delta = (Rotation.from_quat(rot_mean).inv() * Rotation.from_quat(self.ref)).as_rotvec()
        safe = np.where(has, self.s0[:, 0], 1.0)[:, None]
        m = self.m1 / safe
        var = np.maximum(np.maximum(self.m2 / safe - m * m, 0.0), floor)
        return rot_mean, np.where(has[:, None], m + delta, 0.0), np.where(has[:, None], var, np.inf)


@dataclass(eq=False)
class SkillStatistics:
    """What :func:`update` needs of a skill's demonstrations (module docstring): per relation its position
    :class:`Moments` and rotation moments, the joints' and the grasp's, the objects' first/last position sums, the
    durations, the alignment reference and, per demonstration, its path on the skill's axis and its scene's frames
    (L' = 1 slice when they are constant over time, as for every initial-pose reference)."""

    count: int
    duration_sum: float
    positions: list[Moments]
    rotations: list[Any]
    joints: AngleMoments | None
    grasp: Moments | None
    covariance: Moments | None
    objects: dict[str, np.ndarray]                  # name -> (4, d): Σ first, Σ first², Σ last, Σ last²
    reference: list[np.ndarray] = field(default_factory=list)   # Σ of the aligned demos' alignment features
    paths: np.ndarray | None = None                 # (N, L, d) each demo's effector on the skill's normalised time
    scenes: dict[str, np.ndarray] = field(default_factory=dict)  # "origins" (N, K, L', d), "rotations" (N, K, L', d, d)
    trajectory_options: dict = field(default_factory=dict)

    def shape_problem(self, L: int, relations: int) -> str | None:
        """What does not fit a skill of L slices and ``relations`` relations (a field and what was expected), or
        None."""
        if self.count < 1 or len(self.positions) != relations or len(self.rotations) != relations:
            return f"count/positions: expected a positive count and {relations} relations"
        parts = [(f"positions/{i}", m) for i, m in enumerate(self.positions)]
        parts += [(f"rotations/{i}", r) for i, r in enumerate(self.rotations) if r is not None]
        parts += [(k, v) for k, v in (("joints", self.joints), ("grasp", self.grasp), ("covariance", self.covariance))
                  if v is not None]
        for name, part in parts:
            columns = set()
            for f in fields(part):
                a = np.asarray(getattr(part, f.name))
                if f.name in ("method", "shift") or (f.name == "cross" and a.shape[0] == 0):
                    continue
                if a.ndim < 2 or a.shape[0] != L or not np.all(np.isfinite(a)):
                    return f"{name}/{f.name}: expected finite values over {L} slices, got shape {a.shape}"
                if f.name in ("t0", "q", "s1", "s2", "t1", "sin", "cos", "m1", "m2"):
                    columns.add(a.shape[1])
            if len(columns) > 1:
                return f"{name}: expected one number of columns in every array, got {sorted(columns)}"
        if self.paths is not None and (self.paths.ndim != 3 or self.paths.shape[:2] != (self.count, L)):
            return f"paths: expected shape ({self.count}, {L}, d), got {self.paths.shape}"
        return None

    # ------------------------------------------------------------------------------ files
    def to_arrays(self) -> tuple[dict[str, np.ndarray], dict]:
        """Arrays (``statistics/...``) and JSON metadata for the skill file."""
        arrays: dict[str, np.ndarray] = {}
        meta: dict[str, Any] = {"version": STATISTICS_VERSION, "count": self.count, "duration_sum": self.duration_sum,
                                "method": self.positions[0].method if self.positions else "nw",
                                "rotations": [], "objects": list(self.objects), "reference": len(self.reference),
                                "scenes": list(self.scenes), "trajectory_options": self.trajectory_options,
                                "joints": self.joints is not None, "grasp": self.grasp is not None,
                                "covariance": self.covariance is not None, "paths": self.paths is not None}
        for i, m in enumerate(self.positions):
            arrays.update(_arrays(m, f"statistics/positions/{i}"))
        for i, r in enumerate(self.rotations):
            meta["rotations"].append(None if r is None else type(r).__name__)
            if r is not None:
                arrays.update(_arrays(r, f"statistics/rotations/{i}"))
        for key, part in (("joints", self.joints), ("grasp", self.grasp), ("covariance", self.covariance)):
            if part is not None:
                arrays.update(_arrays(part, f"statistics/{key}"))
        for name, a in self.objects.items():
            arrays[f"statistics/objects/{name}"] = a
        for i, a in enumerate(self.reference):
            arrays[f"statistics/reference/{i}"] = a
        if self.paths is not None:
            arrays["statistics/paths"] = self.paths
        for key, a in self.scenes.items():
            arrays[f"statistics/scenes/{key}"] = a
        return arrays, meta

    @classmethod
    def from_arrays(cls, arrays: dict[str, np.ndarray], meta: dict, src: str) -> "SkillStatistics":
        """Read what :meth:`to_arrays` wrote; a missing or non-numeric array is a DataError naming it."""
        try:
            if meta.get("version") != STATISTICS_VERSION:
                raise DataError(f"metadata: statistics: version: expected {STATISTICS_VERSION}, got {meta.get('version')!r}")
            method = str(meta["method"])

            def get(key: str) -> np.ndarray:
                if key not in arrays or arrays[key].dtype.kind not in "fiu":
                    raise DataError(f"{key}: expected a numeric array (the skill's statistics for learn --update)")
                return arrays[key].astype(float)

            positions = []
            i = 0
            while f"statistics/positions/{i}/s0" in arrays:
                positions.append(_from(Moments, arrays, f"statistics/positions/{i}", method=method))
                i += 1
            kinds = {"AngleMoments": AngleMoments, "RotationMoments": RotationMoments}
            rotations = [None if k is None else _from(kinds[k], arrays, f"statistics/rotations/{j}")
                         for j, k in enumerate(meta["rotations"])]
            return cls(
                count=int(meta["count"]), duration_sum=float(meta["duration_sum"]), positions=positions,
                rotations=rotations,
                joints=_from(AngleMoments, arrays, "statistics/joints") if meta["joints"] else None,
                grasp=_from(Moments, arrays, "statistics/grasp", method="nw") if meta["grasp"] else None,
                covariance=(_from(Moments, arrays, "statistics/covariance", method=method)
                            if meta["covariance"] else None),
                objects={n: get(f"statistics/objects/{n}") for n in meta["objects"]},
                reference=[get(f"statistics/reference/{j}") for j in range(int(meta["reference"]))],
                paths=get("statistics/paths") if meta["paths"] else None,
                scenes={k: get(f"statistics/scenes/{k}") for k in meta["scenes"]},
                trajectory_options=dict(meta.get("trajectory_options") or {}))
        except DataError as exc:
            raise DataError(f"{src}: {exc}") from None
        except (KeyError, TypeError, ValueError) as exc:
            raise DataError(f"{src}: metadata: statistics: not valid ({type(exc).__name__}: {exc})") from None


def statistics_meta(meta_json: str) -> dict | None:
    """The ``statistics`` entry of a skill file's metadata, or None."""
    return json.loads(meta_json).get("statistics")
