"""``Skill.update(demo)``: add one demonstration to a learned skill from its sufficient statistics (:mod:`.incremental`).

:func:`initial_statistics` is what :func:`dbnimit.learn` keeps beside the constraints; :func:`update` aligns the
new demonstration to the skill's mean (the task's alignment method), adds its samples to the statistics and
rebuilds every constraint from them, the trajectory model refitted from the per-demonstration summaries. The
old demonstrations are never read again.
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np
from scipy.spatial.transform import Rotation

from ..demonstration import Demonstration, wrap_angle
from ..errors import DataError
from .checked import _on_axis, check_demonstrations
from .constraints import JointConstraint, ObjectStatistics
from .incremental import AngleMoments, Moments, RotationMoments, SkillStatistics, kernel_terms
from .relations import angle_quaternions, reference_trajectory, relation_samples, rotation_tangent

__all__ = ["initial_statistics", "update"]


def _method(task) -> str:
    return "ll" if task.kernel.regression == "ll" else "nw"


def _shift(values: np.ndarray) -> np.ndarray:
    """Per column the mean of the finite values (0 for a column without any): the moments' fixed shift."""
    valid = np.isfinite(values)
    return np.where(valid, values, 0.0).sum(axis=0) / np.maximum(valid.sum(axis=0), 1)


def _relation_values(task, original: Demonstration, aligned: Demonstration):
    """Per relation: (offsets (n, dim), rotations or None) of ``aligned`` (references from ``original``)."""
    return [relation_samples(aligned.effector, reference_trajectory(original, aligned, rel), rel, aligned.name)
            for rel in task.relations]


def _alignment_features(task, demo: Demonstration) -> list[np.ndarray]:
    from ..align.multiple import _leaf_features, signal_series

    return _leaf_features(signal_series(demo, task.alignment.signals), task.alignment.method)


def initial_statistics(task, skill: "Skill", originals: list[Demonstration], aligned: list[Demonstration],
                       trajectory_options: dict | None = None) -> SkillStatistics | None:
    """The statistics of the demonstrations ``skill`` was learned from (None for ``kernel.regression: gp``, which
    has no sufficient statistics of this kind)."""
    if task.kernel.regression == "gp":
        return None
    time = skill.time
    values = [_relation_values(task, o, a) for o, a in zip(originals, aligned)]
    positions, rotations = [], []
    for k, rel in enumerate(skill.relations):
        offsets = np.concatenate([v[k][0] for v in values])
        positions.append(Moments.empty(_method(task), len(time), _shift(offsets)))
        if rel.dims == "pose":
            if rel.dim == 2:
                rotations.append(AngleMoments.empty(Rotation.from_quat(rel.rot_mean).as_rotvec()[:, 2:3]))
            else:
                rotations.append(RotationMoments.empty(rel.rot_mean))
        else:
            rotations.append(None)
    covariance = None
    if skill.relation_covariance is not None:
        stacked = np.concatenate([np.concatenate([v[k][0] for k in range(len(skill.relations))], axis=1) for v in values])
        covariance = Moments.empty(_method(task), len(time), _shift(stacked), cross=True)
    stats = SkillStatistics(
        count=0, duration_sum=0.0, positions=positions, rotations=rotations,
        joints=AngleMoments.empty(skill.joints.mean) if skill.joints is not None else None,
        grasp=Moments.empty("nw", len(time), np.zeros(1)) if skill.grasp is not None else None,
        covariance=covariance, objects={n: np.zeros((4, task.dim)) for n in task.object_names},
        trajectory_options=dict(trajectory_options or {}))
    if task.alignment.method != "none" and len(originals) >= 2:
        stats.reference = [np.zeros_like(f) for f in _alignment_features(task, aligned[0])]
    for o, a in zip(originals, aligned):
        _add(stats, task, skill, o, a)
    return stats


def _add(stats: SkillStatistics, task, skill: "Skill", original: Demonstration, aligned: Demonstration) -> None:
    """Add one demonstration (its original and its aligned version) to ``stats`` in place."""
    time = skill.time
    W, dt = kernel_terms(time, aligned.normalized_time(), task.kernel.bandwidth)
    values = _relation_values(task, original, aligned)
    for k, (offset, rot) in enumerate(values):
        stats.positions[k].add(W, dt, offset)
        if stats.rotations[k] is not None:
            stats.rotations[k].add(W, rot if task.dim == 3 else np.asarray(rot)[:, None])
    if stats.covariance is not None:
        stacked = np.concatenate([v[0] for v in values], axis=1)
        keep = np.all(np.isfinite(stacked), axis=1)
        stats.covariance.add(W[:, keep], dt[:, keep], stacked[keep])
    if stats.joints is not None:
        stats.joints.add(W, aligned.joints)
    if stats.grasp is not None:
        stats.grasp.add(W, dt, np.asarray(aligned.grasp)[:, None])
    for name, acc in stats.objects.items():
        first, last = original.objects[name].position[0], original.objects[name].position[-1]
        acc += np.stack([first, first * first, last, last * last])
    if stats.reference:
        for acc, f in zip(stats.reference, _alignment_features(task, aligned)):
            acc += f
    if stats.trajectory_options.get("fitted"):
        path = original.resample(original.t[0] + time * original.duration).effector.position
        stats.paths = path[None] if stats.paths is None else np.concatenate([stats.paths, path[None]])
        for key, row in zip(("origins", "rotations"), _frame_rows(skill, original)):
            old = stats.scenes.get(key)
            if old is not None and old.shape[2] != row.shape[2]:          # one of them varies over time: keep all L
                old = np.broadcast_to(old, old.shape[:2] + (len(time),) + old.shape[3:])
                row = np.broadcast_to(row, row.shape[:2] + (len(time),) + row.shape[3:])
            stats.scenes[key] = np.array(row) if old is None else np.concatenate([old, row])
    stats.count += 1
    stats.duration_sum += original.duration


def _frame_rows(skill: "Skill", demo: Demonstration) -> tuple[np.ndarray, np.ndarray]:
    """The frames (origins (1, K, L', d), rotations (1, K, L', d, d)) of the demo's initial scene as the trajectory
    model sees them (:func:`.trajectory.scene_frames`); L' = 1 when they do not change over the slices."""
    from .trajectory import demonstration_scene, scene_frames

    origins, rotations = scene_frames(skill.relations, demonstration_scene(demo), skill.seconds, skill.duration)
    if np.all(origins == origins[:, :1]) and np.all(rotations == rotations[:, :1]):
        origins, rotations = origins[:, :1], rotations[:, :1]
    return origins[None], rotations[None]


def _align_to_reference(task, stats: SkillStatistics, demo: Demonstration) -> Demonstration:
    """``demo`` on the common time axis of the skill's aligned demonstrations: DTW (the task's method and band)
    against their mean features; each common step takes the first demo sample the path pairs with it."""
    if not stats.reference:
        return demo
    from ..align.dtw import accumulated_cost, warping_path
    from ..align.multiple import _pair_cost, signal_series

    mean = [r / stats.count for r in stats.reference]
    angle = [a for _, a in signal_series(demo, task.alignment.signals)]
    kinds = ["sqeuclidean" if task.alignment.method == "ddtw" else "wrapped_l1" if a else "euclidean" for a in angle]
    C = _pair_cost(mean, _alignment_features(task, demo), kinds)
    path = warping_path(accumulated_cost(C, task.alignment.band), C)
    L = mean[0].shape[0]
    index = np.array([path[path[:, 0] == k, 1][0] for k in range(L)])
    duration = (stats.duration_sum + demo.duration) / (stats.count + 1)
    aligned = demo.resample(duration * np.linspace(0.0, 1.0, L), at=demo.t[index])
    return Demonstration(aligned.t, effector=aligned.effector, objects=dict(aligned.objects), joints=aligned.joints,
                         grasp=aligned.grasp, name=demo.name, metadata=dict(demo.metadata))


def _objects(stats: SkillStatistics) -> dict[str, ObjectStatistics]:
    n = stats.count
    out = {}
    for name, (s1, s2, e1, e2) in stats.objects.items():
        out[name] = ObjectStatistics(s1 / n, np.sqrt(np.maximum(s2 / n - (s1 / n) ** 2, 0.0)),
                                     e1 / n, np.sqrt(np.maximum(e2 / n - (e1 / n) ** 2, 0.0)))
    return out


def _reexpress(old: "RelationConstraint", rot_mean: np.ndarray) -> np.ndarray | None:
    """The old overlays' rotation tangents re-expressed around the new mean rotation (exact)."""
    if old.demos is None or old.dims != "pose":
        return None if old.demos is None else old.demos[:, :, : old.dim]
    pos, tan = old.demos[:, :, : old.dim], old.demos[:, :, old.dim:]
    if old.dim == 2:
        a_old = Rotation.from_quat(old.rot_mean).as_rotvec()[:, 2]
        a_new = Rotation.from_quat(rot_mean).as_rotvec()[:, 2]
        tan = wrap_angle(a_old[None, :, None] + tan - a_new[None, :, None])
    else:
        D, L, _ = tan.shape
        R_old = Rotation.from_quat(np.tile(old.rot_mean, (D, 1)))
        R_new = Rotation.from_quat(np.tile(rot_mean, (D, 1)))
        tan = (R_new.inv() * R_old * Rotation.from_rotvec(tan.reshape(-1, 3))).as_rotvec().reshape(D, L, 3)
    return np.concatenate([pos, tan], axis=2)


def update(skill: "Skill", demo: Demonstration) -> "Skill":
    """A new skill: ``skill`` with ``demo`` added, from its statistics only (see the module docstring)."""
    task = skill.task
    if skill.statistics is None:
        raise DataError(f"skill {task.name!r}: update: the skill holds no statistics (learned with kernel.regression: "
                        f"gp, or written by an older dbnimit); learn it again from all its demonstrations")
    (demo,) = check_demonstrations(task, [demo])
    stats = _copy(skill.statistics)
    aligned = _align_to_reference(task, stats, demo)
    _add(stats, task, skill, demo, aligned)
    floor, time = task.kernel.variance_floor, skill.time
    on_axis = _on_axis(aligned, time)
    relations = []
    for k, old in enumerate(skill.relations):
        mean, var = stats.positions[k].mean_var(floor.position)
        rot_mean = None
        if old.dims == "pose":
            if old.dim == 2:
                mu, r_mean, r_var = stats.rotations[k].regression(floor.angle, centred=True)
                rot_mean = angle_quaternions(mu[:, 0])
            else:
                rot_mean, r_mean, r_var = stats.rotations[k].regression(floor.angle)
            mean = np.concatenate([mean, r_mean], axis=1)
            var = np.concatenate([var, r_var], axis=1)
        demos = _reexpress(old, rot_mean) if rot_mean is not None else old.demos
        offset, rot = relation_samples(on_axis.effector, reference_trajectory(demo, on_axis, old.spec), old.spec, demo.name)
        new_row = offset if rot_mean is None else np.concatenate([offset, rotation_tangent(rot_mean, rot, old.dim)], axis=1)
        demos = new_row[None] if demos is None else np.concatenate([demos, new_row[None]])
        relations.append(replace(old, mean=mean, var=var, rot_mean=rot_mean, demos=demos))
    joints = None
    if stats.joints is not None:
        mu, _, var = stats.joints.regression(floor.joint, centred=False)
        old_demos = skill.joints.demos
        joints = JointConstraint(mean=mu, var=var, demos=None if old_demos is None else np.concatenate(
            [old_demos, on_axis.joints[None]]))
    grasp = grasp_demos = None
    if stats.grasp is not None:
        g, _ = stats.grasp.mean_var(floor.grasp)
        grasp = np.clip(g[:, 0], 0.0, 1.0)
        grasp_demos = None if skill.grasp_demos is None else np.concatenate([skill.grasp_demos, on_axis.grasp[None]])
    cov = None
    if stats.covariance is not None:
        cov = stats.covariance.covariance(floor.position, task.kernel.shrinkage)
    # the skill's own class: this module builds Skills without importing learning.skill (no import cycle)
    new = type(skill)(task=task, time=time, duration=stats.duration_sum / stats.count, relations=relations,
                      joints=joints, grasp=grasp, objects=_objects(stats),
                      demo_names=list(skill.demo_names) + [demo.name], grasp_demos=grasp_demos,
                      relation_covariance=cov, statistics=stats)
    if stats.trajectory_options.get("fitted"):
        from .trajectory import fit_trajectory_from

        L = len(time)
        origins, rotations = stats.scenes["origins"], stats.scenes["rotations"]
        frames = [(np.broadcast_to(o, o.shape[:1] + (L,) + o.shape[2:]), np.broadcast_to(R, R.shape[:1] + (L,) + R.shape[2:]))
                  for o, R in zip(origins, rotations)]
        options = {k: v for k, v in stats.trajectory_options.items() if k != "fitted"}
        new.trajectory = fit_trajectory_from(new, frames, list(stats.paths), **options)
    return new


def _copy(stats: SkillStatistics) -> SkillStatistics:
    """A deep copy of the statistics' arrays (an update never changes the skill it starts from)."""
    import copy

    return copy.deepcopy(stats)
