"""The one adapter from the learning side to the inference: Skill + Scene + robot → Problem.

Object poses come from ``scene.reference_pose`` (live / initial / fixed-time references) and are
conditioned on (docs/inference.md). Mismatches are reported before any solve: an object the scene
lacks (SceneError), joint constraints of another DoF count, a 2-D skill on an arm (ConfigError),
a start configuration inside an obstacle (SceneError).
"""

from __future__ import annotations

from dataclasses import replace
from functools import lru_cache

import numpy as np

from ..errors import ConfigError, DataError, SceneError
from .kinematics import ChainKinematics, PointKinematics
from .problem import Problem, make_obstacle, make_problem
from .settings import InferenceSettings

__all__ = ["from_skill", "resolve_kinematics", "settings_for", "trajectory_settings"]


@lru_cache(maxsize=16)
def _load_chain(name: str):
    from .. import robots

    return robots.load(name)


def settings_for(skill, settings: InferenceSettings | dict | None) -> InferenceSettings:
    """Explicit settings, else the task's reproduction defaults (obstacle margin and σ, extra factor types and
    their typed parameters)."""
    return _base_settings(skill, settings)


def trajectory_settings(skill, settings=None):
    """Inference settings (the task's by default) with the skill's trajectory model in
    ``factor_params["trajectory_prior"]``
    and the factor ``trajectory_prior`` in the factor set instead of ``motion`` — what ``reproduce`` needs to use
    the model. The chain is a learned Gauss–Markov motion prior, so the random-walk smoothness would count the
    path's smoothness twice (letters: 1.704 with it, docs/benchmarks.md)."""
    if skill.trajectory is None:
        raise DataError(f"skill {skill.task.name!r} has no trajectory model; learn it with learn(task, demos, trajectory=True)")
    base = settings_for(skill, settings)
    # the motion factor's joint-step hinge (factors.joint_velocity) stays when the trajectory prior replaces it
    kept = ("joint_velocity",) if "motion" in base.factors and "joint_velocity" not in base.factors else ()
    factors = tuple(f for f in base.factors if f not in ("motion", "trajectory_prior")) + kept + ("trajectory_prior",)
    from ..factors.trajectory_prior import NAME, Params

    return base.with_(factors=factors, factor_params={**base.factor_params, NAME: Params(model=skill.trajectory)})


def _base_settings(skill, settings: InferenceSettings | dict | None) -> InferenceSettings:
    if settings is not None:
        return InferenceSettings.from_dict(settings) if isinstance(settings, dict) else settings
    spec = getattr(getattr(skill, "task", None), "reproduction", None)
    base = InferenceSettings()
    if spec is None:
        return base
    changes = {"solver": getattr(spec, "solver", base.solver),
               "gtsam_optimizer": getattr(spec, "gtsam_optimizer", base.gtsam_optimizer)}
    obstacles = getattr(spec, "obstacles", None)
    if obstacles is not None:
        changes.update(obstacle_margin=float(obstacles.margin), obstacle_sigma=float(obstacles.sigma))
    extra = tuple(getattr(spec, "factors", ()) or ())
    if extra:
        changes["factors"] = tuple(dict.fromkeys(base.factors + extra))
    params = getattr(spec, "factor_params", None)
    if params:
        changes["factor_params"] = dict(params)
    return base.with_(**changes)


def _with_learned_models(skill, settings: InferenceSettings) -> InferenceSettings:
    """The skill's trajectory model in ``factor_params["trajectory_prior"]`` when that factor is in the set and the
    settings give no model (a task file names the factor; the model is learned data, not a task-file value)."""
    model = getattr(skill, "trajectory", None)
    if model is None or "trajectory_prior" not in settings.factors:
        return settings
    if settings.params("trajectory_prior").model is not None:
        return settings
    from ..factors.trajectory_prior import Params

    return settings.with_(factor_params={**settings.factor_params, "trajectory_prior": Params(model=model)})


def resolve_kinematics(skill, robot, settings: InferenceSettings):
    """Point kinematics for ``robot: point``, else the Chain named by ``robot`` or the task."""
    if robot is None:
        robot = getattr(getattr(skill, "task", None), "robot", "point")
    if isinstance(robot, (ChainKinematics, PointKinematics)):
        kin = robot
    elif robot == "point":
        kin = PointKinematics(skill.dim, settings.point_radius)
    elif isinstance(robot, str):
        kin = ChainKinematics(_load_chain(robot))
    else:
        kin = ChainKinematics(robot)
    if not kin.point and skill.dim != 3:
        raise ConfigError(f"skill '{skill.task.name}': dim = {skill.dim}; a robot arm ({kin.name}) needs a 3-D skill "
                          "(2-D skills run with robot: point)")
    if kin.point and kin.dim != skill.dim:
        raise ConfigError(f"robot: point of dim {kin.dim} for a {skill.dim}-D skill; expected dim {skill.dim}")
    return kin


def _observation_sigma(scene, name: str, default: float) -> float:
    value = getattr(scene, "observation_sigma", None)
    if isinstance(value, dict):
        value = value.get(name)
    return float(value) if value is not None else default


def _start(scene, kin, dim: int) -> np.ndarray | None:
    if scene.start_q is not None:
        if kin.point and scene.start_effector is None:
            return np.asarray(scene.start_q, dtype=float)
        if not kin.point:
            return np.asarray(scene.start_q, dtype=float)
    if scene.start_effector is None:
        return None
    if kin.point:
        return np.asarray(scene.start_effector, dtype=float)
    from .. import ik

    res = ik.solve(kin.chain, np.asarray(scene.start_effector, dtype=float), method="dls")
    if not res.converged:
        raise SceneError(f"scene.start_effector = {np.round(scene.start_effector, 3).tolist()}: not reachable by "
                         f"{kin.name} (IK residual {res.residual:.3f} m); expected a reachable start or start_q")
    return res.q


def from_skill(skill, scene, robot=None, settings: InferenceSettings | dict | None = None) -> Problem:
    """The reproduction problem of ``skill`` in ``scene`` on ``robot`` (None: the task's robot)."""
    settings = _with_learned_models(skill, settings_for(skill, settings))
    kin = resolve_kinematics(skill, robot, settings)
    seconds = np.asarray(skill.seconds, dtype=float)
    D = kin.dim
    keys = [rel.object for rel in skill.relations]
    relations = []
    for rel in skill.relations:
        pose = scene.reference_pose(rel.spec, seconds, skill.duration)
        obj_p = np.asarray(pose.position, dtype=float)
        if obj_p.shape[1] != D:
            raise SceneError(f"objects[{rel.object!r}]: expected {D}-D poses for this skill, got {obj_p.shape[1]}-D")
        R = pose.rotation_matrices()
        obj_R = np.broadcast_to(np.eye(D), (len(seconds), D, D)).copy() if R is None else np.asarray(R, dtype=float)
        dims, mean, var = rel.dims, rel.mean, rel.var
        if dims == "pose" and kin.point:
            # a point has no orientation: the rotation rows would be constant in q, so they are dropped
            dims, mean, var = "position", rel.position_mean, rel.position_var
        relations.append(dict(
            label=rel.object if keys.count(rel.object) == 1 else rel.key, object=rel.object, frame=rel.frame,
            dims=dims, mean=mean, var=var, obj_p=obj_p, obj_R=obj_R,
            rot_mean=rel.rot_mean if dims == "pose" else None,
            obs_sigma=_observation_sigma(scene, rel.object, settings.observation_sigma),
        ))
    joint_mean = joint_var = None
    if skill.joints is not None and not kin.point:
        joint_mean, joint_var = skill.joints.mean, skill.joints.var
        if joint_mean.shape[1] != kin.n:
            raise ConfigError(f"skill '{skill.task.name}': joint constraints have {joint_mean.shape[1]} joints, "
                              f"robot {kin.name!r} has {kin.n}; expected the robot the skill was learned for")
    obstacles = [make_obstacle(o, D, f"obstacle{j}") for j, o in enumerate(scene.obstacles)]
    obstacles += [replace(make_obstacle(o, D, f"arm_obstacle{j}"), carried_free=True)
                  for j, o in enumerate(getattr(scene, "arm_obstacles", ()))]
    if settings.supports and not kin.point:
        obstacles += [replace(make_obstacle(o, D, "table" if j == 0 else f"table{j}"), support=True)
                      for j, o in enumerate(getattr(scene, "supports", ()))]
    grasp = getattr(skill, "grasp", None)
    bodies = getattr(getattr(skill, "task", None), "bodies", None) or {}
    halves = {name: np.asarray(b.size, float) / 2 for name, b in bodies.items() if getattr(b, "size", None) is not None}
    problem = make_problem(kin, seconds, relations, joint_mean, joint_var, obstacles, _start(scene, kin, D), settings,
                           grasp=None if grasp is None or kin.point else grasp, body_halves=halves)
    if not settings.carried_object:
        return problem
    from .carried import carried_body, with_carried

    return with_carried(problem, carried_body(getattr(skill, "task", None), problem))
