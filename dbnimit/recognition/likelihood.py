"""The log-likelihood of a demonstration under a learned skill's DBN (thesis §7.2: recognising a skill).

A skill is a Gaussian per time slice for each relation (and for the joint angles). A new
demonstration, brought onto the skill's time axis by a warp w, has the likelihood

    log p(demo | skill) ≈ max_w [ Σ_i Σ_k log N(v_k(i); μ_k(w(i)), σ²_k(w(i))) + log p(w) ],

v_k the demonstration's relation values (its effector relative to the objects' reference poses in
its own scene, as learning computes them; rotations as tangents around the skill's mean rotation;
joint angles wrapped). The warp is found by dynamic time warping on the local cost
−log N(·) + c_w(i, l), where c_w = ½((s_i − s_l)/σ_w)² is the alignment cost (a Gaussian prior on
how far the demonstration's normalised time s_i may run from the skill's s_l). Skills of different
lengths and dimensions compare through the normalisation: the accumulated cost is divided by the
path's weight (T + L, the slope-weighted DTW of thesis §4.2.1) and by the number of informative
dimensions, so the score is a mean log-likelihood per slice and dimension (nats). The score's part that grows
with how far the demonstration strays (the whitened residuals and the alignment cost, without the skill's
entropy term ½ log 2πσ²) is its ``deviation``, what the "none of these" test bounds (:mod:`.recognize`).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.spatial.transform import Rotation

from ..align.dtw import accumulated_cost, warping_path
from ..demonstration import Demonstration, wrap_angle
from ..errors import DataError
from ..learning.relations import reference_trajectory, relation_samples
from ..learning.skill import Skill

__all__ = ["SkillScore", "score", "local_costs", "WARP_SIGMA", "BAND"]

WARP_SIGMA = 0.1
"""σ_w of the alignment cost, in normalised time: a demonstration running 0.1 of its duration ahead of the
skill costs ½ nat per slice."""
BAND = 0.25
"""Sakoe–Chiba half-width of the warp (normalised time): beyond it a warp is not considered at all."""
_LOG_2PI = float(np.log(2.0 * np.pi))


@dataclass(frozen=True)
class SkillScore:
    """How well one demonstration fits one skill: ``score`` is the mean log-likelihood per slice and dimension
    (nats, higher is better; alignment cost included); ``fit`` and ``alignment`` are its two parts as costs
    (``score = −(fit + alignment)``); ``path`` (K, 2) pairs (demo sample, skill slice)."""

    name: str
    score: float
    fit: float
    alignment: float
    dims: int
    path: np.ndarray
    deviation: float = float("nan")
    """The part of −score that grows with how far the demonstration strays from the skill: the mean ½ r²/σ² per slice
    and dimension plus the alignment cost (≥ 0; −score minus the skill's entropy term ½ log 2πσ² along the path)."""


def _gaussian_nll(resid: np.ndarray, var: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Per (i, l): Σ_d ½ r²/σ² (T, L) and per l: Σ_d ½ log 2πσ² (L,), over the dimensions with finite σ², and the
    count of those (L,). Their sum is the negative log-likelihood.

    ``resid`` (T, L, d), ``var`` (L, d)."""
    finite = np.isfinite(var)
    safe = np.where(finite, var, 1.0)
    quad = np.where(finite[None], 0.5 * resid * resid / safe[None], 0.0).sum(axis=2)
    const = np.where(finite, 0.5 * (np.log(safe) + _LOG_2PI), 0.0).sum(axis=1)
    return quad, const, finite.sum(axis=1)


def _relation_residuals(demo: Demonstration, rel) -> np.ndarray:
    """Residuals (T, L, d) of the demo's values of relation ``rel`` against its mean at every slice."""
    offset, rot = relation_samples(demo.effector, reference_trajectory(demo, demo, rel.spec), rel.spec, demo.name)
    parts = [offset[:, None, :] - rel.position_mean[None]]
    if rel.dims == "pose":
        if rel.dim == 2:
            mean_angle = Rotation.from_quat(rel.rot_mean).as_rotvec()[:, 2]
            tangent = wrap_angle(np.asarray(rot)[:, None] - mean_angle[None])[:, :, None]
        else:
            T, L = len(rot), len(rel.rot_mean)
            inv_mean = Rotation.from_quat(np.repeat(rel.rot_mean[None], T, axis=0).reshape(-1, 4)).inv()
            rots = Rotation.from_quat(np.repeat(rot.as_quat()[:, None], L, axis=1).reshape(-1, 4))
            tangent = (inv_mean * rots).as_rotvec().reshape(T, L, 3)
        parts.append(tangent - rel.rotation_mean[None])
    return np.concatenate(parts, axis=2)


def local_costs(demo: Demonstration, skill: Skill, warp_sigma: float = WARP_SIGMA) -> tuple[np.ndarray, np.ndarray, int]:
    """The DTW local costs of ``demo`` (T samples) against ``skill`` (L slices): the negative log-likelihood
    (T, L) summed over every relation's and the joint constraint's dimensions, the alignment cost (T, L), and
    the mean number of informative dimensions per slice."""
    quad, const, warp, dims = _local_terms(demo, skill, warp_sigma)
    return quad + const[None], warp, dims


def _local_terms(demo: Demonstration, skill: Skill, warp_sigma: float) -> tuple[np.ndarray, np.ndarray, np.ndarray, int]:
    """:func:`local_costs` with the negative log-likelihood in its two parts: Σ ½ r²/σ² (T, L) and Σ ½ log 2πσ² (L,)."""
    if demo.dim != skill.dim:
        raise DataError(f"{demo.name}: effector.position: expected dimension {skill.dim} (skill {skill.task.name!r}), "
                        f"got {demo.dim}")
    for rel in skill.relations:
        if rel.object != "effector" and rel.object not in demo.objects:
            raise DataError(f"{demo.name}: objects: expected {rel.object!r} (relation {rel.key} of skill "
                            f"{skill.task.name!r}), found {', '.join(demo.objects) or 'none'}")
    T, L = demo.length, skill.steps
    quad, const = np.zeros((T, L)), np.zeros(L)
    dims = np.zeros(L)
    for rel in skill.relations:
        q, c, n = _gaussian_nll(_relation_residuals(demo, rel), rel.var)
        quad += q
        const += c
        dims += n
    if skill.joints is not None:
        if demo.joints is None or demo.joints.shape[1] != skill.joints.mean.shape[1]:
            got = "none" if demo.joints is None else f"{demo.joints.shape[1]}"
            raise DataError(f"{demo.name}: joints: expected {skill.joints.mean.shape[1]} joint angles per sample "
                            f"(skill {skill.task.name!r} has joint constraints), got {got}")
        resid = wrap_angle(np.asarray(demo.joints)[:, None, :] - skill.joints.mean[None])
        q, c, n = _gaussian_nll(resid, skill.joints.var)
        quad += q
        const += c
        dims += n
    if not np.any(dims):
        raise DataError(f"skill {skill.task.name!r}: has no informative constraint (every variance is inf)")
    s = demo.normalized_time()
    warp = 0.5 * ((s[:, None] - np.asarray(skill.time)[None, :]) / warp_sigma) ** 2
    return quad, const, warp, max(int(round(float(dims.mean()))), 1)


def _path_weights(path: np.ndarray) -> np.ndarray:
    """Slope weights of the steps of a DTW path (thesis §4.2.1): 2 for a diagonal step (and the start), else 1."""
    steps = np.diff(path, axis=0)
    w = np.where(np.all(steps == 1, axis=1), 2.0, 1.0)
    return np.concatenate([[2.0], w])


def score(demo: Demonstration, skill: Skill, name: str | None = None, *, warp_sigma: float = WARP_SIGMA,
          band: float | None = BAND) -> SkillScore:
    """The mean log-likelihood per slice and dimension of ``demo`` under ``skill`` (see the module docstring)."""
    if not warp_sigma > 0:
        raise DataError(f"warp_sigma: expected a positive normalised time, got {warp_sigma!r}")
    quad, const, warp, dims = _local_terms(demo, skill, warp_sigma)
    C = quad + const[None] + warp
    G = accumulated_cost(C, band)
    path = warping_path(G, C)
    w = _path_weights(path)
    norm = float(w.sum()) * dims
    i, l = path[:, 0], path[:, 1]
    whitened = float(w @ quad[i, l]) / norm
    fit = whitened + float(w @ const[l]) / norm
    alignment = float(w @ warp[i, l]) / norm
    return SkillScore(name=name or skill.task.name, score=-(fit + alignment), fit=fit, alignment=alignment, dims=dims,
                      path=path, deviation=whitened + alignment)
