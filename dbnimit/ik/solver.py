"""The iterative IK loop of thesis §3.6: q ← limits(q + Δq), one method's Δq, for one target or a batch.

Every iteration linearises the forward kinematics (e ≈ J Δq, eq. 3.3), takes the chosen method's
step, adds the null-space pull toward the rest pose for redundant chains, clamps limited joints and
wraps continuous ones. The configuration with the smallest residual seen is returned, so an
unreachable target yields the closest configuration found with ``converged=False``.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..errors import ConfigError
from .limits import JointLimits
from .methods import METHODS, pseudo_inverse
from .settings import IKSettings
from .task import TaskTargets, parse_targets

__all__ = ["IKResult", "BatchIKResult", "solve", "solve_batch", "DEFAULT_TOL"]

DEFAULT_TOL = 1e-4
"""Default convergence tolerance on the residual: 0.1 mm (position) or the weighted pose error norm."""


@dataclass(frozen=True)
class IKResult:
    """Outcome of one IK solve: the best configuration found and how the residual evolved."""

    q: np.ndarray
    converged: bool
    residual: float
    iterations: int
    history: np.ndarray
    method: str


@dataclass(frozen=True)
class BatchIKResult:
    """Outcome of a batch of B solves; ``history`` (B, max_iter + 1) repeats the last residual after a row stops."""

    q: np.ndarray
    converged: np.ndarray
    residual: np.ndarray
    iterations: np.ndarray
    history: np.ndarray
    method: str

    def __len__(self) -> int:
        return len(self.q)

    def __getitem__(self, i: int) -> IKResult:
        """The single result of target ``i`` (history cut to its own iterations)."""
        it = int(self.iterations[i])
        return IKResult(
            q=self.q[i].copy(),
            converged=bool(self.converged[i]),
            residual=float(self.residual[i]),
            iterations=it,
            history=self.history[i, : it + 1].copy(),
            method=self.method,
        )


def solve(
    chain,
    target: np.ndarray,
    q0: np.ndarray | None = None,
    method: str = "dls",
    max_iter: int = 200,
    tol: float = DEFAULT_TOL,
    settings: IKSettings | None = None,
) -> IKResult:
    """Solve IK for one position (3,) or pose (4, 4) target from ``q0`` (default: zeros) by ``method``."""
    settings = _check_settings(settings)
    targets = parse_targets(target, settings.orientation_weight, batched=False)
    q_start = None if q0 is None else _check_q0(chain, q0, batch=None)
    return _run(chain, targets, q_start, method, max_iter, tol, settings)[0]


def solve_batch(
    chain,
    targets: np.ndarray,
    q0: np.ndarray | None = None,
    method: str = "dls",
    max_iter: int = 200,
    tol: float = DEFAULT_TOL,
    settings: IKSettings | None = None,
) -> BatchIKResult:
    """Solve B independent IK problems at once: targets (B, 3) or (B, 4, 4), q0 (n,) or (B, n).

    Uses the chain's vectorised ``fk``/``jacobian``; rows stop individually once converged.
    """
    settings = _check_settings(settings)
    parsed = parse_targets(targets, settings.orientation_weight, batched=True)
    q_start = None if q0 is None else _check_q0(chain, q0, batch=len(parsed))
    return _run(chain, parsed, q_start, method, max_iter, tol, settings)


def _check_settings(settings: IKSettings | None) -> IKSettings:
    if settings is None:
        return IKSettings()
    if not isinstance(settings, IKSettings):
        raise ConfigError(f"ik settings: got {type(settings).__name__}; expected dbnimit.ik.IKSettings or None")
    return settings


def _check_q0(chain, q0: np.ndarray, batch: int | None) -> np.ndarray:
    try:
        q = np.asarray(q0, dtype=float)
    except (TypeError, ValueError):
        raise ConfigError(f"ik q0: could not be read as numbers; expected {chain.n} joint values") from None
    if q.shape == (chain.n,):
        q = q[None]
    elif batch is None or q.shape != (batch, chain.n):
        expected = f"({chain.n},)" if batch is None else f"({chain.n},) or ({batch}, {chain.n})"
        raise ConfigError(f"ik q0: shape {q.shape}; expected {expected} for chain {getattr(chain, 'name', '')!r}")
    if not np.all(np.isfinite(q)):
        raise ConfigError("ik q0: contains NaN or infinity; expected finite joint values")
    return q


def _check_run_arguments(method: str, max_iter: int, tol: float) -> None:
    if method not in METHODS:
        raise ConfigError(f"ik method: {method!r} is unknown; expected one of {', '.join(METHODS)}")
    if isinstance(max_iter, bool) or not isinstance(max_iter, (int, np.integer)) or max_iter < 0:
        raise ConfigError(f"ik max_iter: {max_iter!r}; expected an integer >= 0")
    if not (isinstance(tol, (int, float, np.floating)) and np.isfinite(tol) and tol > 0):
        raise ConfigError(f"ik tol: {tol!r}; expected a finite number > 0")


def _run(
    chain,
    targets: TaskTargets,
    q0: np.ndarray | None,
    method: str,
    max_iter: int,
    tol: float,
    settings: IKSettings,
) -> BatchIKResult:
    """The shared loop behind :func:`solve` and :func:`solve_batch`."""
    _check_run_arguments(method, max_iter, tol)
    step = METHODS[method]
    limits = JointLimits.of_chain(chain)
    q_rest = limits.rest_pose(settings.rest_pose)
    use_nullspace = settings.nullspace_gain > 0.0 and chain.n > targets.dims

    B = len(targets)
    q = np.zeros((B, chain.n)) if q0 is None else np.broadcast_to(q0, (B, chain.n)).copy()
    q = limits.apply(q)
    e = targets.error(_fk(chain, q))
    r = np.linalg.norm(e, axis=1)

    history = np.empty((B, max_iter + 1))
    history[:, 0] = r
    best_q, best_r = q.copy(), r.copy()
    iterations = np.zeros(B, dtype=int)
    active = r > tol

    for it in range(1, max_iter + 1):
        idx = np.flatnonzero(active)
        if idx.size == 0:
            history[:, it:] = r[:, None]
            break
        sub = targets.subset(idx)
        q_a = q[idx]
        J = sub.jacobian(_jacobian(chain, q_a))
        dq = step(J, e[idx], settings)
        if use_nullspace:
            dq = dq + _nullspace_pull(J, q_a, q_rest, limits, settings)
        dq = np.where(np.isfinite(dq), dq, 0.0)
        q_a = limits.apply(q_a + dq)
        e_a = sub.error(_fk(chain, q_a))
        r_a = np.linalg.norm(e_a, axis=1)
        r_a = np.where(np.isfinite(r_a), r_a, np.inf)

        q[idx], e[idx], r[idx] = q_a, e_a, r_a
        iterations[idx] = it
        better = r_a < best_r[idx]
        best_q[idx[better]] = q_a[better]
        best_r[idx[better]] = r_a[better]
        history[:, it] = r
        active[idx] = r_a > tol

    return BatchIKResult(
        q=best_q,
        converged=best_r <= tol,
        residual=best_r,
        iterations=iterations,
        history=history,
        method=method,
    )


def _nullspace_pull(
    J: np.ndarray, q: np.ndarray, q_rest: np.ndarray, limits: JointLimits, settings: IKSettings
) -> np.ndarray:
    """Secondary goal (I − J⁺J) k (q_rest − q) (§3.6.1, "Exploiting Nullspace"): no first-order tip motion."""
    toward_rest = q_rest - q
    if np.any(limits.continuous):
        c = limits.continuous
        toward_rest[:, c] = (toward_rest[:, c] + np.pi) % (2.0 * np.pi) - np.pi
    J_pinv = pseudo_inverse(J, settings.pinv_rcond)
    xi = settings.nullspace_gain * toward_rest
    return xi - np.einsum("...ij,...jk,...k->...i", J_pinv, J, xi)


def _fk(chain, q: np.ndarray) -> np.ndarray:
    """Tip poses (B, 4, 4) from the chain's vectorised forward kinematics."""
    return np.asarray(chain.fk(q), dtype=float).reshape(len(q), 4, 4)


def _jacobian(chain, q: np.ndarray) -> np.ndarray:
    """Geometric Jacobians (B, 6, n) from the chain's vectorised Jacobian."""
    return np.asarray(chain.jacobian(q), dtype=float).reshape(len(q), 6, chain.n)
