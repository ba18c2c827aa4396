"""Tuning constants of the iterative IK methods of thesis §3.6, gathered in one dataclass."""

from __future__ import annotations

from dataclasses import dataclass, fields
from typing import Any

from ..errors import ConfigError

__all__ = ["IKSettings"]


@dataclass(frozen=True)
class IKSettings:
    """Every constant of :func:`dbnimit.ik.solve`; defaults were tuned on Zora (docs/benchmarks.md, "IK study").

    λ, D_max and w_t carry units (m, m, m³ for position tasks) and scale with the arm's size (Zora's
    arm is 0.8 m from shoulder to tool); retune them for much smaller or larger chains.

    Attributes
    ----------
    jt_alpha
        Fixed step α of the Jacobian transpose method ``jt``: Δq = α Jᵀ e (thesis §3.6.2 used 1.0).
    pinv_alpha
        Step α of the pseudoinverse methods: Δq = α J⁺ e (§3.6.1).
    pinv_rcond
        Singular values below ``pinv_rcond`` × the largest are treated as zero in J⁺ (also for the
        null-space projector); keeps the vanilla method finite at exact singularities.
    max_target_step
        D_max (m) of ``pinv_clamped``: the task error is clamped to this Euclidean length per iteration.
    max_joint_step
        a_max (rad, Manhattan norm) of ``pinv_joint_clamped``: ‖Δq‖₁ is clamped to this per iteration.
    dls_lambda
        Constant damping λ of ``dls``: Δq = Jᵀ(JJᵀ + λ²I)⁻¹ e (§3.6.3).
    lambda_max
        λ₀ of ``dls_adaptive``: λ = λ₀(1 − w/w_t)² when w < w_t, else 0 (§3.6.3).
    manipulability_threshold
        w_t of ``dls_adaptive``, in the units of w = sqrt(det(JJᵀ)) (m³ for a position task). Zora's
        position-task w ranges over 0-0.115 m³ (median 0.025), so the default 0.2 keeps some damping
        everywhere (λ ≥ 0.07 m) and full λ₀ at the stretched, singular configurations.
    orientation_weight
        Metres per radian of orientation error in a pose task: the task error is
        [p_target − p, orientation_weight · rotvec(R_target R_currentᵀ)] and the residual its norm,
        so with 0.1 an orientation error of 1° counts like 1.75 mm of position error.
    nullspace_gain
        Gain k of the secondary goal for redundant chains (n > task dimensions):
        Δq += (I − J⁺J) k (q_rest − q) (§3.6.1, "Exploiting Nullspace"); 0 switches it off.
    rest_pose
        The rest configuration q_rest (length n); None = middle of the limits, 0 for unlimited joints.
    """

    jt_alpha: float = 1.0
    pinv_alpha: float = 1.0
    pinv_rcond: float = 1e-8
    max_target_step: float = 0.1
    max_joint_step: float = 0.5
    dls_lambda: float = 0.3
    lambda_max: float = 0.4
    manipulability_threshold: float = 0.2
    orientation_weight: float = 0.1
    nullspace_gain: float = 0.1
    rest_pose: tuple[float, ...] | None = None

    @classmethod
    def for_pose_targets(cls, **overrides: Any) -> "IKSettings":
        """Settings for precise 6-D pose targets on Zora-sized arms: light damping, 0.3 m/rad orientation weight.

        The position-tuned defaults (λ = 0.3 m) converge only linearly and slowly on pose tasks, whose
        smallest singular values are ~0.02-0.06 (measured on Zora); λ ≤ 0.05 converges in < 10 steps.
        """
        values: dict[str, Any] = dict(
            orientation_weight=0.3, dls_lambda=0.03, lambda_max=0.05, manipulability_threshold=1e-3
        )
        values.update(overrides)
        return cls(**values)

    def __post_init__(self) -> None:
        for f in fields(self):
            if f.name == "rest_pose":
                continue
            value: Any = getattr(self, f.name)
            if not isinstance(value, (int, float)) or isinstance(value, bool) or not value >= 0.0 or value == float("inf"):
                raise ConfigError(f"IKSettings: {f.name} = {value!r}; expected a finite number >= 0")
        if self.rest_pose is not None:
            object.__setattr__(self, "rest_pose", tuple(float(v) for v in self.rest_pose))
