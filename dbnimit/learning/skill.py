"""A learned skill: the task, the time axis and every constraint's mean and variance over time.

The on-disk format is one NPZ file (no pickle) holding the arrays and a JSON metadata string
(format name, version, the task, the list of constraints); see docs/tasks.md ("Skill files").
Files are written atomically; an unknown version or a corrupted file is a DataError naming it.
"""

from __future__ import annotations

import json
import os
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from ..errors import ConfigError, DataError
from ..fileio import load_npz, save_npz
from ..task import RelationSpec, Task
from .constraints import JointConstraint, ObjectStatistics

__all__ = ["RelationConstraint", "JointConstraint", "ObjectStatistics", "Skill", "FORMAT_NAME", "FORMAT_VERSION"]

FORMAT_NAME = "dbnimit.skill"
FORMAT_VERSION = 1
TRAJECTORY_FORMAT_VERSION = 3
"""Written when the skill holds a trajectory model (``trajectory/*`` arrays); version 1 files read as before.
Version 2 held the earlier model, whose residual lived in the first relation's frame only: such a file is
refused with a message to learn the skill again (its arrays cannot be read as the per-frame model)."""
SUPERSEDED_TRAJECTORY_VERSION = 2
READABLE_VERSIONS = (FORMAT_VERSION, SUPERSEDED_TRAJECTORY_VERSION, TRAJECTORY_FORMAT_VERSION)


@dataclass(eq=False)
class RelationConstraint:
    """A learned task-space relation (thesis §5.2.1): Gaussian per time step, diagonal covariance.

    ``mean``/``var`` (L, d): the position part (first ``dim`` columns: world p_ee − p_obj, or object
    frame R_objᵀ (p_ee − p_obj)) then, for ``dims == "pose"``, the rotation part (tangent
    log(rot_mean⁻¹ R_objᵀ R_ee): 3 columns in 3-D, 1 in 2-D). ``var`` = inf means no information.
    ``demos`` (D, L, d): the aligned demonstrations' values on the skill's time axis (for plots).
    """

    object: str
    reference: str | float
    frame: str
    dims: str
    dim: int
    mean: np.ndarray
    var: np.ndarray
    rot_mean: np.ndarray | None = None
    demos: np.ndarray | None = None

    @property
    def spec(self) -> RelationSpec:
        """The task's description of this relation."""
        return RelationSpec(object=self.object, reference=self.reference, frame=self.frame, dims=self.dims)

    @property
    def key(self) -> str:
        """Readable unique name, e.g. ``mug@initial/object/pose``."""
        return self.spec.key

    @property
    def position_mean(self) -> np.ndarray:
        """Mean of the position offset (L, dim)."""
        return self.mean[:, : self.dim]

    @property
    def position_var(self) -> np.ndarray:
        """Variance of the position offset (L, dim)."""
        return self.var[:, : self.dim]

    @property
    def rotation_mean(self) -> np.ndarray | None:
        """Mean of the rotation tangent (L, 3 or 1), or None for a position relation."""
        return None if self.dims == "position" else self.mean[:, self.dim :]

    @property
    def rotation_var(self) -> np.ndarray | None:
        """Variance of the rotation tangent (L, 3 or 1), or None for a position relation."""
        return None if self.dims == "position" else self.var[:, self.dim :]


@dataclass(eq=False)
class Skill:
    """A learned skill (see docs/contracts.md): task, normalised time (L,), constraints, mean duration (s)."""

    task: Task
    time: np.ndarray
    duration: float
    relations: list[RelationConstraint]
    joints: JointConstraint | None = None
    grasp: np.ndarray | None = None
    objects: dict[str, ObjectStatistics] = field(default_factory=dict)
    demo_names: list[str] = field(default_factory=list)
    grasp_demos: np.ndarray | None = None
    relation_covariance: np.ndarray | None = None
    """(L, P, P) joint covariance of all relations' position parts stacked in relation order
    (P = dim × number of relations), learned with ``kernel.covariance: joint``; None otherwise."""
    trajectory: Any = None
    """The trajectory-level model (:class:`dbnimit.learning.trajectory.TrajectoryModel`) or None."""
    recognition: dict | None = None
    """What recognition needs beyond the constraints (:mod:`dbnimit.recognition`): ``threshold`` (the "none of
    these" limit on ``statistic``: the largest deviation, or in older files the lowest score) and ``held_out_scores``
    (the held-out values of that statistic), learned by :func:`dbnimit.recognition.calibrate`; None if not calibrated."""
    statistics: Any = None
    """Sufficient statistics for :meth:`update` (:class:`dbnimit.learning.incremental.SkillStatistics`) or None."""

    @property
    def dim(self) -> int:
        """Spatial dimension of the effector (2 or 3)."""
        return self.task.dim

    @property
    def steps(self) -> int:
        """Number of time steps L."""
        return int(len(self.time))

    @property
    def seconds(self) -> np.ndarray:
        """The time axis in seconds (L,): normalised time × mean duration."""
        return self.time * self.duration

    def update(self, demo) -> "Skill":
        """A new skill with ``demo`` added, from this skill's sufficient statistics alone (the old demonstrations are
        not needed): :func:`dbnimit.learning.update.update`."""
        from .update import update

        return update(self, demo)

    def relation(self, key: str) -> RelationConstraint:
        """The relation with this key (``object@reference/frame/dims``) or, if unique, this object name."""
        for r in self.relations:
            if r.key == key:
                return r
        matches = [r for r in self.relations if r.object == key]
        if len(matches) == 1:
            return matches[0]
        raise KeyError(f"no relation {key!r}; relations: {', '.join(r.key for r in self.relations)}")

    # ------------------------------------------------------------------------------------ files
    def save(self, path: str | os.PathLike) -> Path:
        """Write the skill to one NPZ file (arrays + JSON metadata), atomically."""
        arrays: dict[str, np.ndarray] = {"time": self.time}
        relations_meta = []
        for i, r in enumerate(self.relations):
            relations_meta.append(
                {"object": r.object, "reference": r.reference, "frame": r.frame, "dims": r.dims, "dim": r.dim}
            )
            arrays[f"relations/{i}/mean"] = r.mean
            arrays[f"relations/{i}/var"] = r.var
            if r.rot_mean is not None:
                arrays[f"relations/{i}/rot_mean"] = r.rot_mean
            if r.demos is not None:
                arrays[f"relations/{i}/demos"] = r.demos
        if self.joints is not None:
            arrays["joints/mean"] = self.joints.mean
            arrays["joints/var"] = self.joints.var
            if self.joints.demos is not None:
                arrays["joints/demos"] = self.joints.demos
        if self.grasp is not None:
            arrays["grasp"] = self.grasp
        if self.grasp_demos is not None:
            arrays["grasp/demos"] = self.grasp_demos
        if self.relation_covariance is not None:
            arrays["relations/joint_covariance"] = self.relation_covariance
        for name, s in self.objects.items():
            for key in ("initial_mean", "initial_std", "final_mean", "final_std"):
                arrays[f"objects/{name}/{key}"] = getattr(s, key)
        trajectory_meta = None
        if self.trajectory is not None:
            from .trajectory import ARRAY_FIELDS

            tm = self.trajectory
            trajectory_meta = {"relations": list(tm.relations), "kinds": list(tm.kinds), "ridge": tm.ridge, "rank": tm.rank}
            for key in ARRAY_FIELDS:
                arrays[f"trajectory/{key}"] = getattr(tm, key)
        meta = {
            "format": FORMAT_NAME,
            "format_version": FORMAT_VERSION if trajectory_meta is None else TRAJECTORY_FORMAT_VERSION,
            "task": self.task.to_dict(),
            "duration": self.duration,
            "relations": relations_meta,
            "objects": list(self.objects),
            "demo_names": list(self.demo_names),
        }
        if trajectory_meta is not None:
            meta["trajectory"] = trajectory_meta
        if self.statistics is not None:
            stat_arrays, meta["statistics"] = self.statistics.to_arrays()
            arrays.update(stat_arrays)
        if self.recognition is not None:
            meta["recognition"] = {"threshold": float(self.recognition["threshold"]),
                                   "held_out_scores": [float(x) for x in self.recognition.get("held_out_scores", [])],
                                   "statistic": str(self.recognition.get("statistic", "score"))}
        arrays["metadata"] = np.array(json.dumps(meta))
        return save_npz(path, arrays)

    @classmethod
    def load(cls, path: str | os.PathLike) -> "Skill":
        """Read a skill written by :meth:`save`; unknown version, corrupted or incomplete file → DataError."""
        arrays = load_npz(path)
        src = str(path)
        try:
            skill = _from_arrays(arrays, src)
            skill.trajectory = _trajectory_from(arrays, src)
            skill.recognition = _recognition_from(arrays, src)
            stats_meta = json.loads(str(arrays["metadata"])).get("statistics")
            if stats_meta is not None:
                from .incremental import SkillStatistics

                skill.statistics = SkillStatistics.from_arrays(arrays, stats_meta, src)
                problem = skill.statistics.shape_problem(skill.steps, len(skill.relations))
                if problem is not None:
                    raise DataError(f"{src}: statistics/{problem} (the skill's statistics for learn --update)")
            return skill
        except DataError:
            raise
        except ConfigError as exc:
            raise DataError(f"{src}: task: {exc}") from None
        except (KeyError, TypeError, ValueError, IndexError, AttributeError) as exc:
            raise DataError(f"{src}: not a valid dbnimit skill file ({type(exc).__name__}: {exc})") from None


def _recognition_from(arrays: dict[str, np.ndarray], src: str) -> dict | None:
    """The recognition threshold a skill file holds (metadata ``recognition``), or None."""
    rec = json.loads(str(arrays["metadata"])).get("recognition")
    if rec is None:
        return None
    threshold = rec.get("threshold") if isinstance(rec, dict) else None
    scores = rec.get("held_out_scores", []) if isinstance(rec, dict) else None
    statistic = rec.get("statistic", "score") if isinstance(rec, dict) else None   # "score": files before 2026-12-25
    if (isinstance(threshold, bool) or not isinstance(threshold, (int, float)) or not np.isfinite(threshold)
            or not isinstance(scores, list) or not all(isinstance(x, (int, float)) for x in scores)
            or statistic not in ("deviation", "score")):
        raise DataError(f"{src}: metadata: recognition: expected a finite 'threshold', a list 'held_out_scores' and a "
                        f"'statistic' 'deviation' or 'score'")
    return {"threshold": float(threshold), "held_out_scores": [float(x) for x in scores], "statistic": statistic}


def _trajectory_from(arrays: dict[str, np.ndarray], src: str):
    """The trajectory model a version-3 skill file holds (metadata ``trajectory``, arrays ``trajectory/*``), or None."""
    meta = json.loads(str(arrays["metadata"]))
    if meta.get("trajectory") is None:
        return None
    if meta.get("format_version") == SUPERSEDED_TRAJECTORY_VERSION:
        raise DataError(f"{src}: format_version: 2 holds the earlier trajectory model (one residual frame), which this "
                        f"dbnimit no longer reads; learn the skill again from its demonstrations (dbnimit learn)")
    from .trajectory import ARRAY_FIELDS, TrajectoryModel

    values = {}
    for key in ARRAY_FIELDS:
        name = f"trajectory/{key}"
        if name not in arrays or arrays[name].dtype.kind not in "fiu":
            raise DataError(f"{src}: {name}: expected a numeric array (the skill's trajectory model)")
        values[key] = arrays[name].astype(float)
    tmeta = meta["trajectory"]
    model = TrajectoryModel(relations=[str(r) for r in tmeta["relations"]], kinds=[str(k) for k in tmeta["kinds"]],
                            ridge=float(tmeta["ridge"]), rank=int(tmeta["rank"]), **values)
    problem = model.shape_problem()
    if problem is not None:
        raise DataError(f"{src}: trajectory/{problem} (the skill's trajectory model)")
    return model


def _from_arrays(arrays: dict[str, np.ndarray], src: str) -> Skill:
    if "metadata" not in arrays:
        raise DataError(f"{src}: missing field 'metadata'; expected a dbnimit skill file")
    meta_raw = arrays["metadata"]
    if meta_raw.dtype.kind != "U" or meta_raw.shape != ():
        raise DataError(f"{src}: metadata: expected a JSON string")
    try:
        meta: dict[str, Any] = json.loads(str(meta_raw))
    except json.JSONDecodeError as exc:
        raise DataError(f"{src}: metadata: expected JSON ({exc})") from None
    if not isinstance(meta, dict) or meta.get("format") != FORMAT_NAME:
        raise DataError(f"{src}: format: expected {FORMAT_NAME!r}, got {meta.get('format') if isinstance(meta, dict) else meta!r}")
    if meta.get("format_version") not in READABLE_VERSIONS:
        raise DataError(
            f"{src}: format_version: expected {' or '.join(map(str, READABLE_VERSIONS))} (the versions this dbnimit reads), "
            f"got {meta.get('format_version')!r}"
        )

    def get(key: str, required: bool = True) -> np.ndarray | None:
        if key not in arrays:
            if required:
                raise DataError(f"{src}: missing field {key!r}")
            return None
        value = arrays[key]
        if value.dtype.kind not in "fiu":
            raise DataError(f"{src}: {key}: expected a numeric array, got {value.dtype}")
        return value.astype(float)

    task = Task.from_dict(meta["task"], source=f"{src} (embedded task)")
    time = get("time")
    L = len(time)
    relations = []
    for i, rm in enumerate(meta["relations"]):
        mean, var = get(f"relations/{i}/mean"), get(f"relations/{i}/var")
        if mean.shape != var.shape or mean.ndim != 2 or mean.shape[0] != L:
            raise DataError(f"{src}: relations/{i}: expected mean and var of shape ({L}, d), got {mean.shape}, {var.shape}")
        relations.append(
            RelationConstraint(
                object=rm["object"],
                reference=rm["reference"],
                frame=rm["frame"],
                dims=rm["dims"],
                dim=int(rm["dim"]),
                mean=mean,
                var=var,
                rot_mean=get(f"relations/{i}/rot_mean", required=False),
                demos=get(f"relations/{i}/demos", required=False),
            )
        )
    joint_cov = get("relations/joint_covariance", required=False)
    if joint_cov is not None:
        P = sum(r.dim for r in relations)
        if joint_cov.shape != (L, P, P):
            raise DataError(f"{src}: relations/joint_covariance: expected shape ({L}, {P}, {P}), got {joint_cov.shape}")
    joints = None
    if "joints/mean" in arrays:
        joints = JointConstraint(get("joints/mean"), get("joints/var"), get("joints/demos", required=False))
    objects = {
        name: ObjectStatistics(*(get(f"objects/{name}/{k}") for k in ("initial_mean", "initial_std", "final_mean", "final_std")))
        for name in meta.get("objects", [])
    }
    duration = meta["duration"]
    if isinstance(duration, bool) or not isinstance(duration, (int, float)) or not np.isfinite(duration) or duration <= 0:
        raise DataError(f"{src}: duration: expected a positive number of seconds, got {duration!r}")
    _check_values(src, time, relations, joints, get("grasp", required=False), joint_cov, float(duration))
    return Skill(
        task=task,
        time=time,
        duration=float(duration),
        relations=relations,
        joints=joints,
        grasp=get("grasp", required=False),
        objects=objects,
        demo_names=[str(n) for n in meta.get("demo_names", [])],
        grasp_demos=get("grasp/demos", required=False),
        relation_covariance=joint_cov,
    )


MAX_SKILL_SECONDS = 3600.0
"""Longest skill duration accepted on load (s); longer ones come from time stamps in milliseconds."""


def _first_bad(a: np.ndarray, bad: np.ndarray) -> str:
    """The index of the first True of ``bad`` and the value there, for a message."""
    idx = tuple(int(i) for i in np.argwhere(bad)[0])
    return f"{float(a[idx])} at index {list(idx)}"


def _check_values(src: str, time: np.ndarray, relations: list[RelationConstraint], joints: JointConstraint | None,
                  grasp: np.ndarray | None, joint_cov: np.ndarray | None, duration: float) -> None:
    """Values a reproduction can use: finite means, variances > 0 (inf = no information), time in [0, 1]."""
    if time.ndim != 1 or time.size < 2 or not np.all(np.isfinite(time)):
        raise DataError(f"{src}: time: expected at least 2 finite normalised times, got shape {time.shape}")
    if np.any(np.diff(time) <= 0) or time[0] < -1e-9 or time[-1] > 1 + 1e-9:
        raise DataError(f"{src}: time: expected strictly increasing normalised time in [0, 1], "
                        f"got [{time.min():g}, {time.max():g}]")
    if duration > MAX_SKILL_SECONDS:
        raise DataError(f"{src}: duration: expected at most {MAX_SKILL_SECONDS:g} s, got {duration:g} s "
                        f"(were the demonstrations timed in milliseconds?)")
    parts: list[tuple[str, np.ndarray | None, np.ndarray | None]] = [
        (f"relations/{i}", r.mean, r.var) for i, r in enumerate(relations)]
    if joints is not None:
        parts.append(("joints", joints.mean, joints.var))
    for key, mean, var in parts:
        if mean is None or var is None:
            raise DataError(f"{src}: {key}: expected mean and var arrays")
        if mean.shape != var.shape or mean.ndim != 2 or mean.shape[0] != time.size:
            raise DataError(f"{src}: {key}: expected mean and var of shape ({time.size}, d), got {mean.shape}, {var.shape}")
        if not np.all(np.isfinite(mean)):
            raise DataError(f"{src}: {key}/mean: expected finite values, found {_first_bad(mean, ~np.isfinite(mean))}")
        bad = np.isnan(var) | (var <= 0) | (var == -np.inf)
        if np.any(bad):
            raise DataError(f"{src}: {key}/var: expected variances > 0 (inf = no information), "
                            f"found {_first_bad(var, bad)}")
    for i, r in enumerate(relations):
        if r.rot_mean is not None:
            q = r.rot_mean
            if q.shape != (time.size, 4) or not np.all(np.isfinite(q)) or np.any(np.abs(np.linalg.norm(q, axis=1) - 1) > 1e-3):
                raise DataError(f"{src}: relations/{i}/rot_mean: expected ({time.size}, 4) unit xyzw quaternions")
    if grasp is not None:
        if grasp.shape != time.shape or not np.all(np.isfinite(grasp)) or np.any((grasp < -1e-9) | (grasp > 1 + 1e-9)):
            raise DataError(f"{src}: grasp: expected {time.size} probabilities in [0, 1]")
    if joint_cov is not None:
        if not np.all(np.isfinite(joint_cov)):
            raise DataError(f"{src}: relations/joint_covariance: expected finite values")
        diag = np.diagonal(joint_cov, axis1=1, axis2=2)
        if np.any(diag <= 0):
            raise DataError(f"{src}: relations/joint_covariance: expected positive variances on the diagonal")
