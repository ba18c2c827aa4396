"""Every constant of the inference, in one dataclass (one struct for all optimiser settings, as in GPMP2)."""

from __future__ import annotations

from dataclasses import dataclass, field, fields, replace
from typing import Any, Mapping

from ..errors import ConfigError

__all__ = ["SOLVERS", "InferenceSettings", "DEFAULT_FACTORS"]

SOLVERS: tuple[str, ...] = ("numpy", "gtsam")
"""The solver engines ``reproduction.solver`` / ``settings.solver`` names (:mod:`dbnimit.inference.engines`)."""

#: The factor types every reproduction uses unless a task's ``reproduction.factors`` says otherwise.
DEFAULT_FACTORS: tuple[str, ...] = ("observation", "task_constraint", "joint_constraint", "obstacle",
                                     "interpolated_obstacle", "motion", "joint_limits", "carried_self")


@dataclass(frozen=True)
class InferenceSettings:
    """Noise levels, margins and solver constants of the DBN reproduction (docs/inference.md).

    Attributes
    ----------
    factors
        Factor types (module names in ``dbnimit.factors``) making up the graph.
    observation_sigma
        σ (m) of the perception model z → x when the Scene gives none for an object.
    start_sigma
        σ of the start-configuration prior z̃ → q_0 (rad, or m in point mode).
    start_ramp
        Seconds over which the learned constraints' precision ramps in from the robot's measured start
        (:mod:`dbnimit.inference.start_model`); 0 = the learned Gaussians hold from slice 0. Used only when the
        scene gives a start.
    free_start_sigma
        σ of the weak prior on q_0 when the Scene gives no start (keeps the problem well posed).
    velocity_sigma
        σ of the smoothness factor in rad/s (m/s in point mode); the per-step σ is velocity_sigma·Δt.
    obstacle_margin
        Safety margin ε (m) of the obstacle hinge c(d) = ε − d for d < ε.
    obstacle_sigma
        σ_obs (m) whitening the obstacle hinge.
    obstacle_interpolation
        Configurations between consecutive slices at which the hinge is also evaluated
        (``interpolated_obstacle`` factor, τ = k/(m+1)); 0 checks the slices only. Default 2: with one midpoint the
        first optimum collided between slices in 6 of 8 showcase scenes, with two in 2 of 8 (docs/inference.md).
    obstacle_sweep_step, obstacle_sweep_max
        Sampling of the ``swept_obstacle`` factor: each interval is cut into segments over which no
        collision sphere moves more than ``obstacle_sweep_step`` m (between 2 and ``obstacle_sweep_max``).
    sweep_fraction
        Resolution of the collision check between slices (:func:`.judge.sweep`, the check of
        ``Plan.success["collision_free"]`` and of the multi-start): intervals are
        subdivided until no collision sphere moves more than this fraction of the smallest sphere
        radius (of ``obstacle_margin`` for radius-0 spheres) between checked configurations.
    sweep_continuation_rounds, sweep_continuation_ratio
        Ladder baseline only (``strategy: ladder``): when the best batch plan's sweep collides
        (:func:`dbnimit.baselines.ladder.clear_sweep`), it is re-solved with
        the ``swept_obstacle`` hinge at σ_obs · ratio^k, k = 0 … rounds − 1, until the sweep is clear.
    constraint_repair
        A collision-free batch plan that misses task constraints with obstacles present is re-solved with
        stiffened task rows and a thin stiff hinge (ladder baseline only: :func:`dbnimit.baselines.ladder.repair_constraints`).
    solver
        The engine of the batch MAP: "numpy" (the vectorised banded LM, :class:`.batch.BatchSolver`) or "gtsam"
        (gtsam's own optimiser on the factor graph, :class:`.gtsam_engine.GtsamSolver`); both minimise the same
        residuals under the same constraint strategy.
    gtsam_optimizer
        gtsam's optimiser with ``solver: gtsam``: "dogleg" (Powell's dogleg, the default: on the column and U-shape
        scenes it took 25–27 iterations to LM's 23–78 and reached the lower optimum) or "lm" (Levenberg–Marquardt).
    strategy
        How the hard constraints (clearance along the sweep) are met: "augmented_lagrangian"
        (:mod:`dbnimit.inference.constraints`, one LM run with multiplier updates) or "ladder" (the previous
        sequence of re-solves in :mod:`dbnimit.baselines.ladder`, kept as a measured baseline).
    hard_clearance
        δ (m): the hard constraint is clearance ≥ δ at every slice and along the sweep.
    constraint_sigma
        Initial σ = 1/√ρ (m) of the augmented-Lagrangian rows.
    constraint_rounds
        Multiplier updates at most (each followed by a warm LM continuation).
    constraint_penalty_growth
        Factor on ρ when a round did not reduce the violation to a quarter.
    min_variance
        Floor on learned variances (a zero variance would be an infinite weight).
    success_sigmas
        A task constraint counts as met when every residual is within this many σ at slices
        where its σ is finite and below ``success_max_sigma``.
    success_max_sigma, success_max_sigma_rotation
        Only slices where the constraint is this tight (m; rad for rotation rows) are checked.
    conflict_sigmas
        Relations that no pose meets together (a :class:`~dbnimit.inference.judge.Conflict`) count against
        "constraints met" when their best compromise still misses a row by more than this many σ (docs/inference.md).
    max_iterations, tolerance, lambda_initial
        Levenberg–Marquardt: iteration cap, relative cost decrease to stop at, initial damping.
    decrement_tolerance
        A small step stops the LM only where the Gauss–Newton decrement ½ gᵀH⁻¹g (what the local model says is
        left to gain) is below this fraction of the NLL: a creep along a curved valley is not a stop
        (:func:`.batch.decrement`; docs/inference.md, "Convergence").
    absolute_tolerance
        LM also stops when an accepted step lowers the NLL by less than this many nats (a
        likelihood ratio of e^0.01 ≈ 1.01 by default: differences below it do not matter; 1e-3 took the free
        real-task plans from 12 to 26 iterations for < 0.3 nats).
    geodesic_acceleration, geodesic_step, geodesic_ratio
        LM's second-order correction (Transtrum & Sethna 2012): on/off, the finite-difference
        step h of the second directional derivative, and the largest ‖a‖/‖v‖ accepted.
    seeds
        Batch initialisation: "single" (the fused-mean IK seed), "auto" (homotopy seeds around
        obstacles only when the first solution collides) or "all".
    replan_engine
        How :meth:`.replanning.Replanner.replan` re-solves after a change: "batch" (the remaining horizon by the
        batch engine, then iSAM2 loaded at the result) or "isam2" (iSAM2 iterates on the changed factors itself).
    isam2_relinearize_threshold
        iSAM2 relinearises a variable whose step exceeds this (rad; :class:`.isam2.Isam2Solver`).
    isam2_initial_delta
        Initial trust-region radius of iSAM2's dogleg (in the whitened tangent space).
    point_radius
        Radius (m) of the collision sphere around the effector in point mode.
    marginals
        Compute the marginal covariance of every q_t (Plan.marginals).
    carried_object
        The grasped body is part of the robot's collision model while the learned grasp holds, and the gripper's
        ``open`` / ``closed`` spheres act by its state (:mod:`dbnimit.inference.carried`); off: the robot's spheres
        alone, all of them at every slice.
    supports
        The scene's supports (the task's table, :class:`dbnimit.Scene` ``supports``) are obstacles of the robot's
        own spheres at the obstacle margin; the carried object's spheres are exempt from them (it stands on them at
        the grasp and the release). Robots only (not ``robot: point``). Off: the planner does not see the table.
    support_margin
        Clearance (m) from which a support's soft obstacle rows act, where it is below ``obstacle_margin``: the hand
        reaches down to what stands on the table (a 2.4 cm saucer), and the obstacle margin kept it 4 cm above it; the
        hard clearance and the collision check are the same as for every obstacle.
    support_window
        Fraction of the task before each grasp and after each release in which the hand's spheres do not count
        against the supports; they do not while it holds either (:func:`dbnimit.factors.obstacle.support_free`).
    factor_params
        Typed parameters per factor type: ``{name: mapping or the module's Params}``, e.g.
        ``{"joint_limits": {"margin": 0.02}}`` (a task file's ``reproduction.factor_params``); validated by the
        factor module's ``Params`` dataclass, read with :meth:`params`.
    sampling_resolution
        Joint-space step (rad; m in point mode) at which the sampling planner checks a motion
        (:mod:`.sampling`): no joint moves more between two checked configurations (0.05 let paths clip).
    sampling_seconds
        Time budget (s) of one RRT-Connect query and its path simplification.
    sampling_seed
        Seed of OMPL's random number generator for the sampled seeds (the same seed, the same path).
    replan_window
        How the batch replan (``replan_engine: batch``) re-solves after a new obstacle: "window" (only the slices the
        changed scene reaches, from a sampled seed around it, both ends held) or "tail" (the whole remaining horizon).
    replan_window_pad
        Slices the replanning window extends beyond those the new obstacle reaches (within the margin), on each side.
    isam2_execution_threshold, isam2_execution_skip
        The iSAM2 that executes a plan (:meth:`.isam2.Isam2Solver.load` with ``executing``) relinearises a variable
        only when its step exceeds this (rad), every ``isam2_execution_skip`` updates: the plan is converged, an
        observation moves it by the tracking error (at 1e-3 rad every update relinearised and cost 4–30 ms).
    optimizer
        The numpy engine's step near obstacles: "active_set" (LM whose model also holds the hinge rows within
        ``active_set_band`` beyond their margins, :mod:`.active_set`) or "lm" (plain LM on the rows active at the plan,
        the earlier optimiser, kept as the measured baseline). Scenes without obstacles take the same steps either way.
    active_set_band
        How far (m) beyond its margin a hinge row enters the active-set model.
    stall_window, stall_tolerance
        The active-set optimiser also stops (converged) when its last ``stall_window`` accepted steps lowered the NLL
        by less than ``stall_tolerance`` of it together (a creep along a curved valley; 0 = off), at most 100 ×
        ``tolerance`` (so a tightened ``tolerance`` tightens this stop too).
    retry_unmet
        A batch plan that collides or misses its constraints (the verdict's test) with obstacles present is solved once
        more from the MAP of the same problem without its obstacles (supports kept), and the better plan kept
        (collision-free first, then NLL; :func:`.constraints.plan_batch`). Off: the fused seed (and the sampled seeds
        where it collides) only.
    active_set_fallback
        An active-set pass whose damped system is not positive definite (rows it removes leave their distance curvature
        in the blocks) ends the step with the previous pass's step (:func:`.active_set.damped_step`); off: the step
        fails and the damping grows, as when the first pass fails.
    """

    factors: tuple[str, ...] = DEFAULT_FACTORS
    observation_sigma: float = 0.005
    start_sigma: float = 1e-3
    start_ramp: float = 2.0
    free_start_sigma: float = 10.0
    velocity_sigma: float = 1.0
    obstacle_margin: float = 0.05
    obstacle_sigma: float = 0.005
    obstacle_interpolation: int = 2
    obstacle_sweep_step: float = 0.02
    obstacle_sweep_max: int = 32
    sweep_fraction: float = 0.25
    sweep_continuation_rounds: int = 10
    sweep_continuation_ratio: float = 0.7
    constraint_repair: bool = True
    solver: str = "numpy"
    gtsam_optimizer: str = "dogleg"
    strategy: str = "augmented_lagrangian"
    hard_clearance: float = 0.002
    constraint_sigma: float = 0.001
    constraint_rounds: int = 8
    constraint_penalty_growth: float = 10.0
    min_variance: float = 1e-8
    success_sigmas: float = 3.0
    success_max_sigma: float = 0.05
    conflict_sigmas: float = 10.0
    success_max_sigma_rotation: float = 0.35
    max_iterations: int = 600
    tolerance: float = 1e-6
    decrement_tolerance: float = 1e-4
    lambda_initial: float = 1e-5
    absolute_tolerance: float = 1e-2
    geodesic_acceleration: bool = False
    geodesic_step: float = 0.1
    geodesic_ratio: float = 1.5
    seeds: str = "auto"
    replan_engine: str = "batch"
    isam2_relinearize_threshold: float = 1e-3
    isam2_initial_delta: float = 1.0
    point_radius: float = 0.0
    marginals: bool = False
    factor_params: Mapping[str, Any] = field(default_factory=dict, compare=False)
    carried_object: bool = True
    sampling_resolution: float = 0.01
    sampling_seconds: float = 1.0
    sampling_seed: int = 0
    replan_window: str = "window"
    replan_window_pad: int = 3
    isam2_execution_threshold: float = 0.01
    isam2_execution_skip: int = 1
    supports: bool = True
    support_margin: float = 0.01
    support_window: float = 0.1
    optimizer: str = "active_set"
    active_set_band: float = 0.02
    stall_window: int = 10
    stall_tolerance: float = 1e-4
    retry_unmet: bool = True
    active_set_fallback: bool = True

    def __post_init__(self) -> None:
        object.__setattr__(self, "factors", tuple(self.factors))
        for f in fields(self):
            value: Any = getattr(self, f.name)
            if f.name in ("factors", "factor_params", "seeds", "marginals", "geodesic_acceleration", "constraint_repair",
                          "carried_object", "supports", "retry_unmet", "active_set_fallback",
                          "strategy", "solver", "gtsam_optimizer", "replan_engine", "replan_window", "optimizer"):
                continue
            if isinstance(value, bool) or not isinstance(value, (int, float)) or not value >= 0 or value == float("inf"):
                raise ConfigError(f"InferenceSettings: {f.name} = {value!r}; expected a finite number >= 0")
        for name in ("observation_sigma", "start_sigma", "free_start_sigma", "velocity_sigma", "obstacle_sigma",
                     "sweep_fraction", "obstacle_sweep_step", "constraint_sigma", "sampling_resolution",
                     "sampling_seconds"):
            if getattr(self, name) <= 0:
                raise ConfigError(f"InferenceSettings: {name} = {getattr(self, name)!r}; expected a number > 0")
        if not 0.0 < self.sweep_continuation_ratio < 1.0:
            raise ConfigError(f"InferenceSettings: sweep_continuation_ratio = {self.sweep_continuation_ratio!r}; "
                              "expected a number in (0, 1)")
        if self.constraint_penalty_growth <= 1.0:
            raise ConfigError(f"InferenceSettings: constraint_penalty_growth = {self.constraint_penalty_growth!r}; "
                              "expected a number > 1")
        if self.strategy not in ("augmented_lagrangian", "ladder"):
            raise ConfigError(f"InferenceSettings: strategy = {self.strategy!r}; expected 'augmented_lagrangian' or "
                              "'ladder'")
        if self.solver not in SOLVERS:
            raise ConfigError(f"InferenceSettings: solver = {self.solver!r}; expected one of {', '.join(SOLVERS)}")
        if self.replan_engine not in ("batch", "isam2"):
            raise ConfigError(f"InferenceSettings: replan_engine = {self.replan_engine!r}; expected 'batch' or 'isam2'")
        if self.optimizer not in ("active_set", "lm"):
            raise ConfigError(f"InferenceSettings: optimizer = {self.optimizer!r}; expected 'active_set' or 'lm'")
        if self.replan_window not in ("window", "tail"):
            raise ConfigError(f"InferenceSettings: replan_window = {self.replan_window!r}; expected 'window' or 'tail'")
        if self.isam2_execution_skip < 1:
            raise ConfigError(f"InferenceSettings: isam2_execution_skip = {self.isam2_execution_skip!r}; expected a "
                              "whole number >= 1")
        if self.gtsam_optimizer not in ("lm", "dogleg"):
            raise ConfigError(f"InferenceSettings: gtsam_optimizer = {self.gtsam_optimizer!r}; expected 'lm' or "
                              "'dogleg'")
        for name in ("obstacle_interpolation", "obstacle_sweep_max", "sweep_continuation_rounds", "constraint_rounds",
                     "sampling_seed", "isam2_execution_skip", "replan_window_pad", "stall_window"):
            if int(getattr(self, name)) != getattr(self, name):
                raise ConfigError(f"InferenceSettings: {name} = {getattr(self, name)!r}; expected a whole number >= 0")
        for name in ("carried_object", "supports", "retry_unmet", "active_set_fallback"):
            if not isinstance(getattr(self, name), bool):
                raise ConfigError(f"InferenceSettings: {name} = {getattr(self, name)!r}; expected true or false")
        if self.seeds not in ("single", "auto", "all"):
            raise ConfigError(f"InferenceSettings: seeds = {self.seeds!r}; expected 'single', 'auto' or 'all'")
        object.__setattr__(self, "factor_params", _typed_params(self.factor_params))

    def params(self, name: str) -> Any:
        """The typed parameters of factor type ``name``: its module's ``Params`` with the given values over the
        defaults."""
        given = self.factor_params.get(name)
        return given if given is not None else _params_class(name)()

    @classmethod
    def from_dict(cls, values: dict | None, source: str | None = None) -> "InferenceSettings":
        """Settings from a task file's ``reproduction`` mapping; unknown keys are a ConfigError."""
        if values is None:
            return cls()
        if isinstance(values, InferenceSettings):
            return values
        if not isinstance(values, dict):
            raise ConfigError(f"{source or 'settings'}: reproduction: expected a mapping, got {type(values).__name__}")
        known = {f.name for f in fields(cls)}
        unknown = sorted(set(values) - known - {"method", "robot"})
        if unknown:
            raise ConfigError(
                f"{source or 'settings'}: reproduction: unknown key(s) {unknown}; expected some of {sorted(known)}"
            )
        kwargs = {k: v for k, v in values.items() if k in known}
        if "factors" in kwargs:
            if not isinstance(kwargs["factors"], (list, tuple)) or not all(isinstance(x, str) for x in kwargs["factors"]):
                raise ConfigError(f"{source or 'settings'}: reproduction.factors: expected a list of factor names")
        return cls(**kwargs)

    def with_(self, **changes: Any) -> "InferenceSettings":
        """A copy with some fields changed."""
        return replace(self, **changes)


def _params_class(name: str):
    """The ``Params`` dataclass of factor module ``name`` (a ConfigError when the type has none)."""
    from .. import factors

    module = factors.get(name)
    cls = getattr(module, "Params", None)
    if cls is None:
        raise ConfigError(f"reproduction.factor_params.{name}: factor type {name!r} takes no parameters")
    return cls


def _typed_params(values: Mapping[str, Any] | None) -> dict[str, Any]:
    """``{name: Params}`` from mappings or Params instances; unknown types or fields are ConfigErrors."""
    if values is None:
        return {}
    if not isinstance(values, Mapping):
        raise ConfigError(f"reproduction.factor_params: expected a mapping of factor type -> parameters, "
                          f"got {type(values).__name__}")
    out = {}
    for name, given in values.items():
        cls = _params_class(str(name))
        if isinstance(given, cls):
            out[name] = given
            continue
        if not isinstance(given, Mapping):
            raise ConfigError(f"reproduction.factor_params.{name}: expected a mapping of parameters, got {given!r}")
        known = {f.name for f in fields(cls)}
        unknown = sorted(set(given) - known)
        if unknown:
            raise ConfigError(f"reproduction.factor_params.{name}: unknown parameter(s) {unknown}; expected some of "
                              f"{sorted(known)}")
        out[name] = cls(**dict(given))
    return out
