"""Baselines for recognition, on the same folds as :func:`dbnimit.recognition.recognize`.

- :class:`NearestNeighbour`: DTW nearest neighbour (thesis §4.2.1's DTW, slope-weighted, Euclidean)
  of the effector path against every training demonstration; the class of the nearest one.
- :class:`HiddenMarkovModel`: one left-right HMM with full-covariance Gaussian emissions per class
  on the effector positions, trained by Baum–Welch from a k-bins initialisation (as PbDlib's
  ``init_hmm_kbins`` and EM); a demonstration goes to the class of the highest log-likelihood per
  sample (forward algorithm). Implemented here in numpy/scipy.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Sequence

import numpy as np
from scipy.special import logsumexp

from ..align.dtw import dtw
from ..demonstration import Demonstration
from ..errors import DataError

__all__ = ["NearestNeighbour", "HiddenMarkovModel", "HMM_STATES"]

HMM_STATES = 8
"""States of the left-right HMM per class (PbDlib's handwriting examples use 5–10)."""


class NearestNeighbour:
    """DTW 1-nearest-neighbour over labelled demonstrations (Euclidean local cost on effector positions)."""

    def __init__(self, demos: Sequence[Demonstration], labels: Sequence[str], band: float | None = 0.25):
        if len(demos) != len(labels) or not demos:
            raise DataError(f"nearest neighbour: expected as many labels as demos (>= 1), got {len(labels)} and {len(demos)}")
        self.paths = [np.asarray(d.effector.position) for d in demos]
        self.labels = list(labels)
        self.band = band

    def distances(self, demo: Demonstration) -> np.ndarray:
        """Normalised DTW distance of ``demo`` to every training demonstration."""
        x = np.asarray(demo.effector.position)
        return np.array([dtw(x, y, band=self.band).distance for y in self.paths])

    def classify(self, demo: Demonstration) -> str:
        """The label of the nearest training demonstration."""
        return self.labels[int(np.argmin(self.distances(demo)))]


@dataclass
class HiddenMarkovModel:
    """A left-right HMM: initial log-probabilities (K,), log transition matrix (K, K), Gaussian means (K, d) and
    covariances (K, d, d)."""

    log_start: np.ndarray
    log_trans: np.ndarray
    means: np.ndarray
    covs: np.ndarray

    @classmethod
    def fit(cls, sequences: Sequence[np.ndarray], states: int = HMM_STATES, iterations: int = 20,
            reg: float = 1e-2) -> "HiddenMarkovModel":
        """Baum–Welch from a k-bins start (each sequence cut into ``states`` equal time bins); ``reg`` is added to
        every covariance's diagonal (in units², as PbDlib's regularisation)."""
        seqs = [np.asarray(s, dtype=float) for s in sequences]
        if not seqs or any(s.ndim != 2 or len(s) < states for s in seqs):
            raise DataError(f"HMM: expected sequences (T, d) with T >= {states}")
        d = seqs[0].shape[1]
        bins = [np.minimum((np.arange(len(s)) * states) // len(s), states - 1) for s in seqs]
        X, B = np.concatenate(seqs), np.concatenate(bins)
        means = np.stack([X[B == k].mean(0) for k in range(states)])
        covs = np.stack([np.cov(X[B == k].T) + reg * np.eye(d) for k in range(states)])
        stay = 1.0 - states / np.mean([len(s) for s in seqs])
        trans = np.zeros((states, states))
        for k in range(states):
            trans[k, k] = stay if k < states - 1 else 1.0
            if k < states - 1:
                trans[k, k + 1] = 1.0 - stay
        start = np.full(states, 1e-12)
        start[0] = 1.0
        with np.errstate(divide="ignore"):
            model = cls(np.log(start / start.sum()), np.log(trans), means, covs)
        for _ in range(iterations):
            model = model._em_step(seqs, reg)
        return model

    def _log_emission(self, x: np.ndarray) -> np.ndarray:
        """log N(x; μ_k, Σ_k) (..., K) of samples x (..., d)."""
        K, d = self.means.shape
        out = np.empty(x.shape[:-1] + (K,))
        for k in range(K):
            L = np.linalg.cholesky(self.covs[k])
            z = np.linalg.solve(L, (x - self.means[k]).reshape(-1, d).T).T.reshape(x.shape)
            out[..., k] = -0.5 * (z * z).sum(-1) - np.log(np.diag(L)).sum() - 0.5 * d * np.log(2 * np.pi)
        return out

    def _forward(self, e: np.ndarray) -> np.ndarray:
        """log α (N, T, K) of log emissions ``e`` (N, T, K), in the log domain with a max shift per step."""
        A = np.exp(self.log_trans)
        N, T, K = e.shape
        la = np.empty((N, T, K))
        la[:, 0] = self.log_start + e[:, 0]
        with np.errstate(divide="ignore"):
            for t in range(1, T):
                m = la[:, t - 1].max(axis=1, keepdims=True)
                la[:, t] = np.log(np.exp(la[:, t - 1] - m) @ A) + m + e[:, t]
        return la

    def _forward_backward(self, x: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Forward-backward over N sequences of one length x (N, T, d) at once: log-likelihoods (N,), posteriors
        γ (N, T, K), expected transition counts (K, K)."""
        e = self._log_emission(x)
        A = np.exp(self.log_trans)
        N, T, K = e.shape
        la, lb = self._forward(e), np.zeros((N, T, K))
        with np.errstate(divide="ignore"):
            for t in range(T - 2, -1, -1):
                v = e[:, t + 1] + lb[:, t + 1]
                m = v.max(axis=1, keepdims=True)
                lb[:, t] = np.log(np.exp(v - m) @ A.T) + m
        ll = np.logaddexp.reduce(la[:, -1], axis=1)
        gamma = np.exp(la + lb - ll[:, None, None])
        log_xi = la[:, :-1, :, None] + self.log_trans + (e[:, 1:] + lb[:, 1:])[:, :, None, :] - ll[:, None, None, None]
        return ll, gamma, np.exp(logsumexp(log_xi.reshape(-1, K, K), axis=0))

    def _em_step(self, seqs: list[np.ndarray], reg: float) -> "HiddenMarkovModel":
        K, d = self.means.shape
        counts, xs, gammas = np.zeros((K, K)), [], []
        for T in sorted({len(s) for s in seqs}):
            x = np.stack([s for s in seqs if len(s) == T])
            _, g, xi = self._forward_backward(x)
            counts += xi
            xs.append(x.reshape(-1, d))
            gammas.append(g)
        starts = np.concatenate([g[:, 0] for g in gammas])
        X, G = np.concatenate(xs), np.concatenate([g.reshape(-1, K) for g in gammas])
        w = G.sum(0) + 1e-12
        means = (G.T @ X) / w[:, None]
        covs = np.stack([((X - means[k]).T * G[:, k]) @ (X - means[k]) / w[k] + reg * np.eye(d) for k in range(K)])
        with np.errstate(divide="ignore"):
            log_trans = np.log(counts / np.maximum(counts.sum(axis=1, keepdims=True), 1e-300))
            log_start = np.log(starts.mean(axis=0))
        return HiddenMarkovModel(log_start, log_trans, means, covs)

    def log_likelihood(self, x: np.ndarray) -> float:
        """Mean log-likelihood per sample of the sequence ``x`` (T, d)."""
        x = np.asarray(x, dtype=float)
        la = self._forward(self._log_emission(x[None]))
        return float(np.logaddexp.reduce(la[0, -1])) / len(x)
