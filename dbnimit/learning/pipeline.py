"""``learn(task, demos) -> Skill``: align the demonstrations, then regress every constraint over time.

Thesis §5.3: the demonstrations are brought onto one time axis (§4.2, via
:func:`dbnimit.align.align_demonstrations` unless the task says ``method: none``), every sample
of every demonstration becomes a (normalised time, relation value) pair, and kernel regression
gives a Gaussian per time step and dimension for each relation, for the joint angles (circular)
and for the grasp signal.
"""

from __future__ import annotations

from typing import Sequence

import numpy as np
from scipy.spatial.transform import Rotation

from ..demonstration import Demonstration
from ..errors import DataError
from ..task import RelationSpec, Task
from .checked import _on_axis, check_demonstrations
from .joints import circular_regression
from .regression import gaussian_process, joint_covariance, local_linear, nadaraya_watson
from .relations import reference_trajectory, regress_rotation, relation_samples, rotation_tangent
from .skill import JointConstraint, ObjectStatistics, RelationConstraint, Skill

__all__ = ["learn", "check_demonstrations", "align_for_task"]

REGRESSIONS = ("nw", "ll", "gp")


def align_for_task(task: Task, demos: list[Demonstration]) -> list[Demonstration]:
    """The demonstrations aligned as the task's ``alignment`` section says (unchanged for ``method: none``)."""
    spec = task.alignment
    if spec.method == "none" or len(demos) < 2:
        return demos
    from ..align import align_demonstrations

    return list(align_demonstrations(demos, method=spec.method, signals=spec.signals, band=spec.band))


def _learn_relation(
    task: Task,
    rel: RelationSpec,
    originals: list[Demonstration],
    aligned: list[Demonstration],
    on_axis: list[Demonstration],
    time: np.ndarray,
    regression: str,
) -> RelationConstraint:
    floor = task.kernel.variance_floor
    h = task.kernel.bandwidth
    t_all, off_all, rot_all = [], [], []
    for orig, al in zip(originals, aligned):
        offset, rot = relation_samples(al.effector, reference_trajectory(orig, al, rel), rel, al.name)
        t_all.append(al.normalized_time())
        off_all.append(offset)
        rot_all.append(rot)
    t_samples = np.concatenate(t_all)
    offsets = np.concatenate(off_all)
    if regression == "gp":
        mean, var = gaussian_process(time, t_samples, offsets, h, floor.position)
    elif regression == "ll":
        mean, var = local_linear(time, t_samples, offsets, h, floor.position)
    else:
        mean, var = nadaraya_watson(time, t_samples, offsets, h, floor.position)
    overlays = [relation_samples(d.effector, reference_trajectory(o, d, rel), rel, d.name) for o, d in zip(originals, on_axis)]
    overlay_parts = [np.stack([offset for offset, _ in overlays])]
    rot_mean = None
    if rel.dims == "pose":
        if task.dim == 2:
            rotations = np.concatenate(rot_all)
        else:
            rotations = Rotation.concatenate(rot_all)
        rot_mean, r_mean, r_var = regress_rotation(time, t_samples, rotations, task.dim, h, floor.angle)
        mean = np.concatenate([mean, r_mean], axis=1)
        var = np.concatenate([var, r_var], axis=1)
        overlay_parts.append(np.stack([rotation_tangent(rot_mean, rot, task.dim) for _, rot in overlays]))
    return RelationConstraint(
        object=rel.object,
        reference=rel.reference,
        frame=rel.frame,
        dims=rel.dims,
        dim=task.dim,
        mean=mean,
        var=var,
        rot_mean=rot_mean,
        demos=np.concatenate(overlay_parts, axis=2),
    )


def _relation_covariance(
    task: Task, originals: list[Demonstration], aligned: list[Demonstration], time: np.ndarray, regression: str
) -> np.ndarray:
    """Joint covariance (L, P, P) of all relations' position offsets, stacked in relation order.

    Residuals around the same local fits as the per-relation regression ("ll" for local-linear,
    the weighted mean otherwise — also for "gp"), so the diagonal matches the relations' variances.
    """
    t_samples = np.concatenate([al.normalized_time() for al in aligned])
    stacked = np.concatenate([
        np.concatenate([relation_samples(al.effector, reference_trajectory(orig, al, rel), rel, al.name)[0]
                        for rel in task.relations], axis=1)
        for orig, al in zip(originals, aligned)
    ])
    return joint_covariance(time, t_samples, stacked, task.kernel.bandwidth, method="ll" if regression == "ll" else "nw",
                            floor=task.kernel.variance_floor.position, shrinkage=task.kernel.shrinkage)


def _object_statistics(task: Task, demos: list[Demonstration]) -> dict[str, ObjectStatistics]:
    stats = {}
    for name in task.object_names:
        first = np.stack([d.objects[name].position[0] for d in demos])
        last = np.stack([d.objects[name].position[-1] for d in demos])
        stats[name] = ObjectStatistics(first.mean(0), first.std(0), last.mean(0), last.std(0))
    return stats


def learn(task: Task, demos: Sequence[Demonstration], *, regression: str | None = None,
          trajectory: bool | dict | None = None) -> Skill:
    """Learn a :class:`Skill` from demonstrations (thesis §5.3): align, then regress every constraint.

    ``regression`` (default: the task's ``kernel.regression``): ``"nw"`` (Nadaraya–Watson, §5.3.1),
    ``"ll"`` (local-linear: the same kernel, a weighted line instead of a weighted constant; position
    parts only, rotations and joints stay Nadaraya–Watson) or ``"gp"`` (Gaussian process, §5.3.2,
    position parts only; slower, for comparison — see docs/benchmarks.md). With
    ``kernel.covariance: joint`` the skill also holds the relations' joint position covariance.
    """
    if not isinstance(task, Task):
        raise DataError(f"learn: expected a dbnimit.Task, got {type(task).__name__}")
    if regression is None:
        regression = task.kernel.regression
    if regression not in REGRESSIONS:
        raise DataError(f"learn: regression: expected 'nw', 'll' or 'gp', got {regression!r}")
    originals = check_demonstrations(task, demos)
    aligned = align_for_task(task, originals)
    time = np.linspace(0.0, 1.0, task.reproduction.steps)
    on_axis = [_on_axis(d, time) for d in aligned]
    relations = [_learn_relation(task, rel, originals, aligned, on_axis, time, regression) for rel in task.relations]

    h = task.kernel.bandwidth
    floor = task.kernel.variance_floor
    t_samples = np.concatenate([d.normalized_time() for d in aligned])
    joints = None
    if task.joint_constraints:
        q = np.concatenate([d.joints for d in aligned])
        mu, _, var = circular_regression(time, t_samples, q, h, floor.joint)
        joints = JointConstraint(mean=mu, var=var, demos=np.stack([d.joints for d in on_axis]))
    grasp = grasp_demos = None
    if all(d.grasp is not None for d in aligned):
        g, _ = nadaraya_watson(time, t_samples, np.concatenate([d.grasp for d in aligned]), h, floor.grasp)
        grasp = np.clip(g[:, 0], 0.0, 1.0)
        grasp_demos = np.stack([d.grasp for d in on_axis])
    relation_cov = None
    if task.kernel.covariance == "joint" and task.relations:
        relation_cov = _relation_covariance(task, originals, aligned, time, regression)
    skill = Skill(
        task=task,
        time=time,
        duration=float(np.mean([d.duration for d in originals])),
        relations=relations,
        joints=joints,
        grasp=grasp,
        objects=_object_statistics(task, originals),
        demo_names=[d.name for d in originals],
        grasp_demos=grasp_demos,
        relation_covariance=relation_cov,
    )
    if trajectory is None:
        trajectory = "trajectory_prior" in tuple(getattr(task.reproduction, "factors", ()) or ())
    if trajectory:
        from .trajectory import fit_trajectory

        options = trajectory if isinstance(trajectory, dict) else {}
        unknown = sorted(set(options) - {"ridge", "rank", "white"})
        if unknown:
            raise DataError(f"learn: trajectory: unknown option(s) {unknown}; expected 'ridge', 'rank' and/or 'white'")
        skill.trajectory = fit_trajectory(skill, originals, **options)
    from .update import initial_statistics

    skill.statistics = initial_statistics(task, skill, originals, aligned,
                                          {"fitted": True, **options} if trajectory else None)
    return skill

