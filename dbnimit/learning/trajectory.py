"""A trajectory-level model: one Gaussian over the whole motion, conditioned on the scene (ProMP-style).

The per-slice constraints (kernel regression, :mod:`.regression`) say how far the effector strays
from each relation's mean at every time, but not how the whole path co-varies with where the
objects are. This model keeps that: for every training demonstration n it takes the path the
per-slice model predicts in that demonstration's own scene, ``base_n`` (the GLS / product fusion of
the relations, :func:`dbnimit.gaussians.correlated_fusion`), and the residual of the demonstration
against it. Each relation k views that residual in its own frame, ``g_{k,n} = R_kᵀ (x_n − base_n)``
(L·d numbers), and regresses it on the scene as that frame sees it, z_k (the other relations'
reference poses in frame k):

    g_k = μ_k + Γ_k (z_k − μ_z,k) + …

Γ_k is the conditional mean of g_k given z_k under the empirical joint Gaussian with the feature
covariance regularised, Γ_k = (Z̃ᵀZ̃ + λ N I)⁻¹ Z̃ᵀ G_k (standardised features Z̃): the features are
treated as noisy measurements of the task parameters (noise variance λ in standardised units, the
observation noise of ProMP's conditioning). λ → ∞ gives the per-slice model plus the mean residual;
λ = 0 the plain empirical conditioning (which overfits 8–9 demonstrations: docs/benchmarks.md).
The frames' predictions δ_k enter as corrections of their relations' per-slice means, which the GLS
fusion then combines with the per-slice weights: the frame that pins a slice (the target's at the end
of a reach) predicts that slice's residual, in the coordinates where it is linear in the scene (where
the reach starts, seen from the target). With world-frame relations every frame sees the same
residual and the same features, and the model reduces to one regression.

What the corrections leave, expressed in the frame F of the skill's first relation, is the path's
covariance: U (rank r, their principal directions) plus a per-slice floor ``white``.
Conditioning on a new scene (:meth:`TrajectoryModel.condition`) gives the mean and the full (L·d)²
covariance of the path in world coordinates; the factor ``trajectory_prior``
(factors/trajectory_prior.py) enters it into the DBN as a Gauss–Markov chain (:func:`markov_chain`),
where the MAP conditions it further on the observed start.
"""

from __future__ import annotations

from dataclasses import dataclass, replace
from typing import Sequence

import numpy as np

from ..demonstration import Demonstration
from ..errors import DataError, SceneError

__all__ = ["TrajectoryModel", "demonstration_scene", "fit_trajectory", "ARRAY_FIELDS", "scene_frames", "relation_frames_of", "markov_chain",
           "relation_covariance_of", "fit_trajectory_from", "DEFAULT_RIDGE", "DEFAULT_RANK", "WHITE_FRACTION"]

DEFAULT_RIDGE = 2.0
"""λ of the feature regression (standardised feature units × N): chosen once over letters and reach_target (the
``trajectory`` method, λ 0.5 / 1 / 2 / 3 / 100: reach_target RMSE 4.550 / 4.497 / 4.473 / 4.471 / 4.499, endpoint
2.362 / 2.416 / 2.468 / 2.497 / 2.596; letters 1.667 at λ 1, 1.670 at 3, 1.673 at 100)."""
DEFAULT_RANK = 1
"""Rank of the residual covariance factor U (at most N − 1 of the training demonstrations). Chosen once over
letters and reach_target with :data:`WHITE_FRACTION` (grid rank 1/2/4/8 × white 0.05/0.2/1: letters 1.672–1.674
throughout; reach_target's inner leave-one-out, ``bench real --chain cv``, picks (1, 1.0) in 6 of its 9 folds)."""
ARRAY_FIELDS = ("means", "covariance", "feature_mean", "feature_scale", "feature_counts", "residual_mean", "gain",
                "basis", "white")
"""The model's arrays, as a skill file stores them (``trajectory/<field>``)."""
WHITE_FRACTION = 1.0
"""Per-slice white variance as a fraction of the mean residual variance (plus the task's position floor): how much
of the residual the chain treats as independent per slice (larger: weaker coupling between neighbouring slices)."""


def _rotation_features(R: np.ndarray) -> np.ndarray:
    """A rotation's features: (cos, sin) in 2-D, its first two columns in 3-D (linear in R)."""
    if R.shape == (2, 2):
        return np.array([R[0, 0], R[1, 0]])
    return R[:, :2].T.reshape(-1)


def scene_frames(relations, scene, seconds: np.ndarray, duration: float) -> tuple[np.ndarray, np.ndarray]:
    """Origins (K, L, d) and rotations (K, L, d, d) of the poses the relations refer to in ``scene``."""
    from .relations import rotation_matrices

    origins, rotations = [], []
    for rel in relations:
        ref = scene.reference_pose(rel.spec, seconds, duration)
        origins.append(np.asarray(ref.position, dtype=float))
        R = rotation_matrices(ref) if rel.frame == "object" else np.broadcast_to(np.eye(rel.dim), (len(seconds), rel.dim, rel.dim))
        rotations.append(np.asarray(R, dtype=float))
    return np.stack(origins), np.stack(rotations)


def relation_frames_of(problem) -> tuple[np.ndarray, np.ndarray]:
    """Origins (K, L, D) and rotations (K, L, D, D) of an inference Problem's relations (world-frame ones: I)."""
    L, D = problem.L, problem.kin.dim
    origins = np.stack([np.asarray(r.obj_p, dtype=float) for r in problem.relations])
    rotations = np.stack([np.asarray(r.obj_R, dtype=float) if r.frame == "object"
                          else np.broadcast_to(np.eye(D), (L, D, D)) for r in problem.relations])
    return origins, rotations


def relation_covariance_of(skill) -> np.ndarray:
    """(L, P, P) covariance of the stacked relation position offsets: the skill's joint one, else block-diagonal."""
    if skill.relation_covariance is not None:
        return np.asarray(skill.relation_covariance, dtype=float)
    L, dim = skill.steps, skill.dim
    P = dim * len(skill.relations)
    C = np.zeros((L, P, P))
    for k, rel in enumerate(skill.relations):
        idx = np.arange(k * dim, (k + 1) * dim)
        C[:, idx, idx] = rel.position_var
    return C


@dataclass(eq=False)
class TrajectoryModel:
    """A Gaussian over the whole effector path given the scene (module docstring).

    ``relations``: the objects of the skill's relations in order (the frame F of the covariance is relation
    0's pose); ``kinds``: their frames ("world" | "object"); ``means`` (K, L, d) their position means and
    ``covariance`` (L, K·d, K·d) their stacked covariance, for the per-slice base path. Per relation k, in its
    own frame: ``residual_mean[k]`` (L, d) and the rows of ``gain`` (p, L·d) = Γ_k for its ``feature_counts[k]``
    features (frame 0's first; ``feature_mean``/``feature_scale`` (p,) standardise them). In F: ``basis``
    (L·d, r) = U and ``white`` (L, d). ``ridge`` λ and ``rank`` r as fitted.
    """

    relations: list[str]
    kinds: list[str]
    means: np.ndarray
    covariance: np.ndarray
    feature_mean: np.ndarray
    feature_scale: np.ndarray
    feature_counts: np.ndarray
    residual_mean: np.ndarray
    gain: np.ndarray
    basis: np.ndarray
    white: np.ndarray
    ridge: float
    rank: int

    def shape_problem(self) -> str | None:
        """What is inconsistent about the arrays' shapes (a field and what was expected), or None."""
        K, shape = len(self.relations), np.shape(self.residual_mean)
        if len(self.kinds) != K or len(shape) != 3 or shape[0] != K:
            return f"residual_mean: expected ({K}, L, d) for the {K} relations, got {shape}"
        _, L, d = shape
        counts = np.asarray(self.feature_counts)
        p = int(counts.sum()) if counts.shape == (K,) else -1
        expected = {"means": (K, L, d), "covariance": (L, K * d, K * d), "feature_counts": (K,), "feature_mean": (p,),
                    "feature_scale": (p,), "gain": (p, L * d), "white": (L, d)}
        for name, want in expected.items():
            if np.shape(getattr(self, name)) != want:
                return f"{name}: expected shape {want}, got {np.shape(getattr(self, name))}"
        if np.ndim(self.basis) != 2 or np.shape(self.basis)[0] != L * d:
            return f"basis: expected shape ({L * d}, r), got {np.shape(self.basis)}"
        return None

    @property
    def L(self) -> int:
        """Number of time slices."""
        return int(self.residual_mean.shape[1])

    @property
    def dim(self) -> int:
        """Spatial dimension d."""
        return int(self.residual_mean.shape[2])

    def fused(self, origins: np.ndarray, rotations: np.ndarray, corrections: np.ndarray | None = None) -> np.ndarray:
        """The GLS fusion (L, d) of the relations in these frames, their means shifted by ``corrections``
        (K, L, d; each in its relation's frame): the per-slice model's path when None."""
        from ..gaussians import correlated_fusion

        K = len(self.relations)
        means = self.means if corrections is None else self.means + corrections
        mean, _ = correlated_fusion([rotations[k] for k in range(K)], [origins[k] for k in range(K)],
                                    [means[k] for k in range(K)], self.covariance)
        return mean

    def frame_features(self, k: int, origins: np.ndarray, rotations: np.ndarray) -> np.ndarray:
        """The scene as relation k's frame sees it: the other relations' reference origins (and rotations, object
        frames) in that frame, at slice 0."""
        pk, Rk = origins[k, 0], rotations[k, 0]
        out = [np.zeros(0)]
        for j in range(len(self.relations)):
            if j == k:
                continue
            out.append(Rk.T @ (origins[j, 0] - pk))
            if self.kinds[j] == "object":
                out.append(_rotation_features(Rk.T @ rotations[j, 0]))
        return np.concatenate(out)

    def features(self, origins: np.ndarray, rotations: np.ndarray) -> np.ndarray:
        """All frames' features (p,), frame 0's first (:meth:`frame_features`)."""
        return np.concatenate([self.frame_features(k, origins, rotations) for k in range(len(self.relations))])

    def corrections(self, origins: np.ndarray, rotations: np.ndarray) -> np.ndarray:
        """Each relation's predicted residual δ_k = μ_k + Γ_k z̃_k (K, L, d), in its own frame."""
        return self.corrections_of(self.features(origins, rotations))

    def corrections_of(self, features: np.ndarray) -> np.ndarray:
        """:meth:`corrections` from the scene's features (p,) (:meth:`features`)."""
        z = (np.asarray(features, dtype=float) - self.feature_mean) / self.feature_scale
        ends = np.cumsum(np.asarray(self.feature_counts, dtype=int))
        K, L, d = self.residual_mean.shape
        out = np.array(self.residual_mean, dtype=float)
        for k in range(K):
            rows = slice(int(ends[k] - self.feature_counts[k]), int(ends[k]))
            out[k] += (z[rows] @ self.gain[rows]).reshape(L, d)
        return out

    def condition(self, origins: np.ndarray, rotations: np.ndarray,
                  start: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
        """Mean (L, d) and covariance (L·d, L·d) of the path in world coordinates, given the relations' frames
        (and, with ``start``, the effector's observed first position: exact Gaussian conditioning on x_0)."""
        origins, rotations = np.asarray(origins, dtype=float), np.asarray(rotations, dtype=float)
        if origins.shape[:2] != (len(self.relations), self.L):
            raise SceneError(f"trajectory model: expected frames of {len(self.relations)} relations over {self.L} slices, "
                             f"got {origins.shape[:2]}")
        L, d = self.L, self.dim
        mean = self.fused(origins, rotations, self.corrections(origins, rotations))
        cov_F = self.basis @ self.basis.T + np.diag(self.white.reshape(-1))
        big_R = np.kron(np.eye(L), rotations[0, 0])
        cov = big_R @ cov_F @ big_R.T
        if start is not None:
            gain = np.linalg.solve(cov[:d, :d], cov[:d, :]).T                  # (L·d, d)
            mean = mean + (gain @ (np.asarray(start, dtype=float) - mean[0])).reshape(L, d)
            cov = cov - gain @ cov[:d, :]
            cov = 0.5 * (cov + cov.T)
        return mean, cov


def demonstration_scene(demo: Demonstration):
    """The scene a demonstration started in: its objects' initial poses and the effector's start (what the
    leave-one-out protocol gives of a held-out demonstration)."""
    from ..scene import Scene

    objects = {}
    for name, tr in demo.objects.items():
        pose = {"position": tr.position[0]}
        if tr.orientation is not None:
            pose["orientation"] = tr.orientation[0]
        objects[name] = pose
    return Scene(objects=objects, start_effector=demo.effector.position[0])


def _training_frames(skill, demo: Demonstration) -> tuple[np.ndarray, np.ndarray]:
    return scene_frames(skill.relations, demonstration_scene(demo), skill.seconds, skill.duration)


def fit_trajectory(skill, demos: Sequence[Demonstration], ridge: float | Sequence[float] = DEFAULT_RIDGE,
                   rank: int = DEFAULT_RANK, white: float = WHITE_FRACTION) -> TrajectoryModel | list[TrajectoryModel]:
    """Fit the trajectory model of ``skill`` (its relations' per-slice Gaussians) to its training demonstrations.

    ``ridge`` = λ (∞: no feature regression; a sequence: one model per λ, sharing the residuals), ``rank``
    = r of the residual factor, ``white`` = the per-slice white variance as a fraction of the mean residual
    variance (:data:`WHITE_FRACTION`). The demonstrations' frames are their objects at their first sample.
    """
    demos = list(demos)
    if not skill.relations:
        raise DataError(f"trajectory model: skill {skill.task.name!r} has no task-space relation")
    if len(demos) < 2:
        raise DataError(f"trajectory model: expected at least 2 demonstrations, got {len(demos)}")
    ridges = [ridge] if np.ndim(ridge) == 0 else list(ridge)
    if not all(r >= 0 for r in ridges) or int(rank) != rank or rank < 0:
        raise DataError(f"trajectory model: expected ridge >= 0 and a whole rank >= 0, got {ridge!r}, {rank!r}")
    if not (np.isfinite(white) and white > 0):
        raise DataError(f"trajectory model: white: expected a fraction > 0 of the residual variance, got {white!r}")
    frames = [_training_frames(skill, dm) for dm in demos]
    paths = [dm.resample(dm.t[0] + skill.time * dm.duration).effector.position for dm in demos]
    return fit_trajectory_from(skill, frames, paths, ridge, rank, white)


def fit_trajectory_from(skill, frames: Sequence[tuple[np.ndarray, np.ndarray]], paths: Sequence[np.ndarray],
                        ridge: float | Sequence[float] = DEFAULT_RIDGE, rank: int = DEFAULT_RANK,
                        white: float = WHITE_FRACTION) -> TrajectoryModel | list[TrajectoryModel]:
    """:func:`fit_trajectory` from what it takes of each demonstration: its scene's frames (origins, rotations) and
    its effector path (L, d) on the skill's normalised time (what :func:`dbnimit.learning.incremental` keeps)."""
    ridges = [ridge] if np.ndim(ridge) == 0 else list(ridge)
    L, d = skill.steps, skill.dim
    K = len(skill.relations)
    template = dict(
        relations=[r.object for r in skill.relations], kinds=[r.frame for r in skill.relations],
        means=np.stack([r.position_mean for r in skill.relations]), covariance=relation_covariance_of(skill))
    probe = TrajectoryModel(**template, feature_mean=np.zeros(0), feature_scale=np.zeros(0),
                            feature_counts=np.zeros(K), residual_mean=np.zeros((K, L, d)), gain=np.zeros((0, L * d)),
                            basis=np.zeros((L * d, 0)), white=np.ones((L, d)), ridge=0.0, rank=0)
    frames, paths = list(frames), [np.asarray(x, dtype=float) for x in paths]
    fusion = _Fusion(probe, frames)
    bases = fusion.mean(probe.means)
    G, Z = [], []
    for (origins, rotations), x, base in zip(frames, paths, bases):
        residual = x - base
        G.append((np.swapaxes(rotations, -1, -2) @ residual[None, :, :, None]).reshape(K, L * d))   # R_kᵀ r per slice
        Z.append([probe.frame_features(k, origins, rotations) for k in range(K)])
    G = np.asarray(G)                                                             # (N, K, L·d)
    N = len(G)
    features = [np.concatenate(z) for z in Z]                                     # (p,) per demo, frame 0's first
    Zk = [np.asarray([z[k] for z in Z]).reshape(N, -1) for k in range(K)]          # per frame (N, p_k)
    counts = np.array([z.shape[1] for z in Zk])
    means = [z.mean(0) for z in Zk]
    scales = [np.where(z.std(0) > 1e-12, z.std(0), 1.0) for z in Zk]
    Zs = [(z - m) / sc for z, m, sc in zip(Zk, means, scales)]
    residual_mean = G.mean(0).reshape(K, L, d)
    floor = float(skill.task.kernel.variance_floor.position)
    models = []
    for lam in ridges:
        gains = []
        for k in range(K):
            Gc = G[:, k] - G[:, k].mean(0)
            if counts[k] and np.isfinite(lam):
                gains.append(np.linalg.solve(Zs[k].T @ Zs[k] + lam * N * np.eye(counts[k]), Zs[k].T @ Gc))
            else:
                gains.append(np.zeros((counts[k], L * d)))
        model = TrajectoryModel(**template, feature_mean=np.concatenate(means), feature_scale=np.concatenate(scales),
                                feature_counts=counts.astype(float), residual_mean=residual_mean,
                                gain=np.concatenate(gains, axis=0), basis=np.zeros((L * d, 0)), white=np.ones((L, d)),
                                ridge=float(lam), rank=int(rank))
        # what the corrections leave, in F (relation 0's frame at slice 0): the path's covariance
        fitted = fusion.mean(model.means[None] + np.stack([model.corrections_of(z) for z in features]))
        E = np.stack([((x - f) @ R[0, 0]).reshape(-1) for x, f, (_, R) in zip(paths, fitted, frames)])
        r = min(int(rank), N - 1)
        basis = np.zeros((L * d, 0))
        if r > 0:
            basis = _principal_basis(E / np.sqrt(N), r)
        models.append(replace(model, basis=basis, white=np.full((L, d), float(white) * float(np.mean(E ** 2)) + floor)))
    return models[0] if np.ndim(ridge) == 0 else models


def _principal_basis(E: np.ndarray, rank: int) -> np.ndarray:
    """U_r S_r of the thin SVD of Eᵀ (E: N × m, N ≪ m) from the N × N Gram matrix E Eᵀ = V S² Vᵀ: U S = Eᵀ V.
    O(N² m) instead of an SVD of the m × N matrix; each column's largest entry is made positive (the SVD's sign is
    arbitrary too, and the model only uses U Uᵀ)."""
    values, vectors = np.linalg.eigh(E @ E.T)
    order = np.argsort(values)[::-1][:rank]
    basis = E.T @ vectors[:, order]
    signs = np.sign(basis[np.argmax(np.abs(basis), axis=0), np.arange(basis.shape[1])])
    return basis * np.where(signs == 0, 1.0, signs)


class _Fusion:
    """:meth:`TrajectoryModel.fused` of N scenes' frames under one model's covariance, factored once for any means.

    The GLS fusion (:func:`dbnimit.gaussians.correlated_fusion`) is linear in the relations' means: per scene n and
    slice t, x̂ = M_{n,t} (b_{n,t} + μ_t) with b = [R_kᵀ p_k]_k and M = Λ⁻¹ Hᵀ C⁻¹, Λ = Hᵀ C⁻¹ H. C⁻¹ is the same
    for every scene (one inverse per slice, not one solve per scene and slice), and M serves the base paths and the
    corrected ones alike (the trajectory fit fuses the same frames twice)."""

    def __init__(self, model: TrajectoryModel, frames) -> None:
        K, L = len(model.relations), model.L
        origins = np.stack([o for o, _ in frames])                              # (N, K, L, d)
        rotations = np.stack([R for _, R in frames])                            # (N, K, L, d, d)
        C = np.array(model.covariance, dtype=float)                             # (L, P, P)
        known = np.isfinite(np.einsum("tii->ti", C))
        C = np.where(known[:, :, None] & known[:, None, :], C, 0.0)
        idx = np.arange(C.shape[1])
        C[:, idx, idx] = np.where(known, C[:, idx, idx], 1.0)
        H = np.concatenate([np.swapaxes(rotations[:, k], -1, -2) for k in range(K)], axis=2)   # (N, L, P, d)
        H = np.where(known[None, :, :, None], H, 0.0)
        CiH = np.linalg.inv(C)[None] @ H                                         # matmul, not einsum: BLAS-fast
        precision = np.swapaxes(H, -1, -2) @ CiH
        precision = 0.5 * (precision + np.swapaxes(precision, -1, -2))
        flat = precision.reshape((-1,) + precision.shape[2:])
        eig = np.linalg.eigvalsh(flat)
        bad = np.flatnonzero(eig[:, 0] <= 1e-12 * np.maximum(eig[:, -1], np.finfo(float).tiny))
        if bad.size:
            raise SceneError(f"fusion: no constraint fixes the effector in every direction at step {bad[0] % L}")
        self.operator = np.linalg.solve(precision, np.swapaxes(CiH, -1, -2))    # M (N, L, d, P)
        self.offsets = np.concatenate([(np.swapaxes(rotations[:, k], -1, -2) @ origins[:, k, ..., None])[..., 0]
                                       for k in range(K)], axis=2)                 # b (N, L, P)
        self.known = known

    def mean(self, means: np.ndarray) -> np.ndarray:
        """The fused paths (N, L, d) with the relations' means (K, L, d), or one set per scene (N, K, L, d)."""
        means = np.asarray(means, dtype=float)
        stacked = np.concatenate(list(np.moveaxis(means, -3, 0)), axis=-1)           # (L, P) or (N, L, P)
        z = np.where(self.known, self.offsets + stacked, 0.0)
        return (self.operator @ z[..., None])[..., 0]


def markov_chain(mean: np.ndarray, cov: np.ndarray) -> tuple[np.ndarray, list[np.ndarray], list[np.ndarray]]:
    """The first-order Gauss–Markov chain with the same slice and pair marginals as N(mean, cov).

    p(x_0) Π p(x_{t+1} | x_t): the KL-closest chain to the full Gaussian, and block-tridiagonal in
    precision, so the banded batch solver takes it. Returns the whitening W_0 (d, d) of slice 0
    (rows W_0 (x_0 − m_0)), and per pair t the gain A_t (d, d) and whitening V_t (d, d) of the rows
    V_t (x_{t+1} − m_{t+1} − A_t (x_t − m_t)). Its MAP alone is ``mean``.
    """
    L, d = mean.shape
    S = cov.reshape(L, d, L, d)

    def whitening(C: np.ndarray) -> np.ndarray:
        return np.linalg.inv(np.linalg.cholesky(0.5 * (C + C.T)))

    W0 = whitening(S[0, :, 0, :])
    gains, whites = [], []
    for t in range(L - 1):
        Saa, Sba, Sbb = S[t, :, t, :], S[t + 1, :, t, :], S[t + 1, :, t + 1, :]
        A = np.linalg.solve(Saa, Sba.T).T
        gains.append(A)
        whites.append(whitening(Sbb - A @ Sba.T))
    return W0, gains, whites
