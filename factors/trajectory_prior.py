"""The trajectory-level model of the skill as factors: the path's Gaussian given the scene, as a Gauss–Markov chain.

:class:`dbnimit.learning.trajectory.TrajectoryModel` is a Gaussian over the whole effector path (all
slices jointly, low rank + a per-slice floor), conditioned on the scene's objects. Its precision is
dense: every slice is coupled to every other, while the batch solver is banded (block-tridiagonal,
docs/inference.md). So the conditioned Gaussian N(m, S) enters as its first-order Markov chain with
the same slice-0 and pair marginals (:func:`dbnimit.learning.trajectory.markov_chain`):

    slice 0:        W_0 (p_0 − m_0)
    pair (t, t+1):  V_t (p_{t+1} − m_{t+1} − A_t (p_t − m_t)),  A_t = S_{t+1,t} S_{t,t}⁻¹,

p_t = FK(q_t) (the effector itself in point mode). The chain keeps how neighbouring slices co-vary
(an obstacle pushing slice t moves slices t ± k along the learned directions, decaying through the
gains) and its MAP alone is m; the start prior (factor ``observation``) then conditions the chain on
the observed start, which propagates through A_t as in ProMP conditioning. Long-range couplings
beyond what the chain carries are lost; conditioning on the start, end and objects themselves is
exact, because it happens on the full Gaussian before the solve.

The model comes from :class:`Params` ``model`` (``settings.factor_params["trajectory_prior"]``; a
TrajectoryModel: ``learn(..., trajectory=...)`` puts one in ``skill.trajectory``, and
:func:`dbnimit.inference.adapter.trajectory_settings` puts it into the settings). Named in a task's
``reproduction.factors`` without it, the factor is a ConfigError.
"""

from __future__ import annotations

import numpy as np

from dataclasses import dataclass
from typing import Any

from ..errors import ConfigError
from ._terms import PairContext, PairTerm, SliceContext, SliceTerm

NAME = "trajectory_prior"
DESCRIPTION = "trajectory-level Gaussian over the whole path given the objects, as a Gauss-Markov chain (slice 0 + pairs)"
JUDGED = False  # a learned trajectory-level prior (soft), not a request


@dataclass(frozen=True)
class Params:
    """``model``: the skill's :class:`dbnimit.learning.trajectory.TrajectoryModel` (None: not given)."""

    model: Any = None


def chain_rows(model, problem) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """The conditioned mean m (L, D), W_0 (D, D), gains A (L−1, D, D) and whitenings V (L−1, D, D) for ``problem``."""
    from dbnimit.learning.trajectory import markov_chain, relation_frames_of

    if len(problem.relations) != len(model.relations) or [r.object for r in problem.relations] != list(model.relations):
        raise ConfigError(f"factor_params.trajectory_prior.model: the model has relations {model.relations}, the problem "
                          f"{[r.object for r in problem.relations]}; expected the skill the model was fitted to")
    if model.L != problem.L or model.dim != problem.kin.dim:
        raise ConfigError(f"factor_params.trajectory_prior.model: the model has {model.L} slices of dimension {model.dim}, "
                          f"the problem {problem.L} of {problem.kin.dim}")
    mean, cov = model.condition(*relation_frames_of(problem))
    W0, gains, whites = markov_chain(mean, cov)
    return mean, W0, np.asarray(gains), np.asarray(whites), cov


def join_from_start(problem, mean: np.ndarray, W0: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The chain's mean (L, D) and row weights (L,) after the start model of the inference
    (:mod:`dbnimit.inference.start_model`): a robot that starts where the chain's slice-0 Gaussian does not
    hold it (some whitened component beyond ``settings.success_sigmas``) joins the learned path over
    ``settings.start_ramp`` seconds: the mean is shifted by (1 − w(t)) (start − m_0) and the rows are scaled by
    √w (weight 0 at slice 0, variance / w), as every learned constraint is. Without it, a Zora starting at its
    home pose had the slice-0 row at 39σ and the chain pulled slices 5–11 back towards the demonstrated start
    (docs/learning.md). A start the chain holds leaves it as learned (weights 1)."""
    from dbnimit.inference.start_model import blended_mean, start_weights

    L = mean.shape[0]
    settings = problem.settings
    if problem.start_q is None or settings.start_ramp <= 0:
        return mean, np.ones(L)
    start = problem.kin.evaluate(np.asarray(problem.start_q, dtype=float)[None, :]).p[0]
    if np.all(np.abs(W0 @ (start - mean[0])) <= settings.success_sigmas):
        return mean, np.ones(L)
    w = start_weights(np.asarray(problem.t, dtype=float), settings.start_ramp)
    return blended_mean(mean, start, w), np.sqrt(w)


def build(problem) -> list:
    """D rows at slice 0 and D rows per pair (see the module docstring), joined from the robot's start
    (:func:`join_from_start`)."""
    model = problem.settings.params(NAME).model
    if model is None:
        raise ConfigError("factor trajectory_prior: factor_params.trajectory_prior.model: expected the skill's trajectory "
                          "model "
                          "(learn(task, demos, trajectory=True), then dbnimit.inference.adapter.trajectory_settings(skill, settings))")
    if problem.L < 2:
        return []
    m, W0, A, V, _ = chain_rows(model, problem)
    m, weight = join_from_start(problem, m, W0)
    W0 = weight[0] * W0
    V = weight[1:, None, None] * V
    D = problem.kin.dim

    def evaluate_slice(ctx: SliceContext):
        idx = np.asarray(ctx.idx)
        first = (idx == 0)[:, None]
        r = np.where(first, (ctx.kin.p - m[idx]) @ W0.T, 0.0)
        if not ctx.jacobians:
            return r, None
        J = np.where(first[:, :, None], np.einsum("ij,kjn->kin", W0, ctx.kin.Jp), 0.0)
        return r, J

    def evaluate_pair(pctx: PairContext):
        t = np.asarray(pctx.idx)
        a, b = pctx.at(0.0), pctx.at(1.0)
        ea, eb = a.kin.p - m[t], b.kin.p - m[t + 1]
        inner = eb - np.einsum("kij,kj->ki", A[t], ea)
        r = np.einsum("kij,kj->ki", V[t], inner)
        if not pctx.jacobians:
            return r, None, None
        VA = np.einsum("kij,kjl->kil", V[t], A[t])
        return r, -np.einsum("kij,kjn->kin", VA, a.kin.Jp), np.einsum("kij,kjn->kin", V[t], b.kin.Jp)

    return [SliceTerm(NAME + "_start", D, evaluate_slice, {"trajectory_start": slice(0, D)}),
            PairTerm(NAME, D, evaluate_pair, {"trajectory": slice(0, D)}, fractions=(0.0, 1.0))]
