"""Benchmark and test fixtures (not part of the library): the showcase scenes of the thesis's reproduction experiments on Zora (§6.1.2), with the
synthetic demonstrations their skill is learned from.

- :func:`column_scene` — pick-and-place with a column of four spheres between the pick and the
  place position (fig 6.7): the transport path at transport height runs through it.
- :func:`u_shape_scene` — a U-shaped obstacle open towards the pick side around the transport
  path (fig 6.10): the greedy potential field is trapped inside it, a global method goes around.
- :func:`appearing_obstacle_scene` — the pick-and-place scene with a sphere that appears on the
  transport path half-way through the run (fig 6.8, for incremental replanning).

Every builder returns a :class:`Showcase` holding the task, the demonstrations (straight pick →
place motions at a transport height, start and pick positions varied per demonstration) and the
scene to reproduce in; ``showcase.learn()`` learns the skill with :func:`dbnimit.learn`.
The geometry is documented, with numbers, in docs/baselines.md ("Showcase scenes").
:func:`simulator_check` replays a joint trajectory in PyBullet against a scene's obstacles (the
robot's real collision geometry, not the sphere model the planners use).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np

from dbnimit.demonstration import Demonstration, Trajectory
from dbnimit.errors import ConfigError
from dbnimit.execution.obstacle_layouts import (PICK, PLACE, TRANSPORT_HEIGHT, column_obstacles, fitted_u_shape,
                                                u_shape_obstacles)
from dbnimit.scene import Scene, Sphere
from dbnimit.task import Task

__all__ = [
    "Showcase",
    "PICK",
    "PLACE",
    "TRANSPORT_HEIGHT",
    "START_EFFECTOR",
    "pick_and_place_task",
    "synthetic_demonstrations",
    "column_obstacles",
    "fitted_u_shape",
    "u_shape_obstacles",
    "column_scene",
    "u_shape_scene",
    "U_SHAPE_TRANSPORT_SPREAD",
    "appearing_obstacle_scene",
    "zora_start_q",
    "SimulatorCheck",
    "simulator_check",
]

START_EFFECTOR = np.array([0.4, 0.3, 1.4])
"""Effector position the demonstrations start near, and the reproduction's start (m)."""
APPROACH = 0.1  # m above the pick/place position at which the hand descends vertically


@dataclass
class Showcase:
    """A named showcase: task, demonstrations and the scene to reproduce in.

    ``events`` lists scene changes during the run as (seconds, Scene), e.g. an obstacle appearing.
    """

    name: str
    task: Task
    demos: list[Demonstration]
    scene: Scene
    description: str
    events: list[tuple[float, Scene]] = field(default_factory=list)

    def learn(self) -> Any:
        """The skill learned from the demonstrations with :func:`dbnimit.learn` (thesis §5.3)."""
        from dbnimit.learning import learn

        return learn(self.task, self.demos)


def pick_and_place_task(steps: int = 100, robot: str = "zora") -> Task:
    """The pick-and-place task of thesis §6.1: relations to the mug's initial position and to the
    target, world frame, positions only; joint constraints off (Zora's body differs from the
    demonstrator's, §6.1.2)."""
    return Task.from_dict(
        {
            "name": "pick_and_place",
            "robot": robot,
            "dim": 3,
            "objects": [{"name": "mug", "moving": True}, "target"],
            "relations": [
                {"object": "mug", "reference": "initial", "frame": "world"},
                {"object": "target", "reference": "initial", "frame": "world"},
            ],
            "joint_constraints": "off",
            "reproduction": {"steps": steps},
        },
        source="dbnimit.bench._scenes.pick_and_place_task",
    )


def _min_jerk(s: np.ndarray) -> np.ndarray:
    """Minimum-jerk time scaling 10s³ − 15s⁴ + 6s⁵ of s ∈ [0, 1] (smooth starts and stops)."""
    s = np.clip(s, 0.0, 1.0)
    return s**3 * (10.0 - 15.0 * s + 6.0 * s**2)


def _through_waypoints(times: np.ndarray, knots: np.ndarray, points: np.ndarray) -> np.ndarray:
    """Positions (T, 3) at ``times`` moving between ``points`` (K, 3) at ``knots`` (K,), min-jerk per segment."""
    out = np.empty((len(times), 3))
    seg = np.clip(np.searchsorted(knots, times, side="right") - 1, 0, len(knots) - 2)
    s = (times - knots[seg]) / (knots[seg + 1] - knots[seg])
    w = _min_jerk(s)[:, None]
    out[:] = points[seg] + w * (points[seg + 1] - points[seg])
    return out


def synthetic_demonstrations(n: int = 6, pick: np.ndarray = PICK, place: np.ndarray = PLACE,
                             transport_height: float = TRANSPORT_HEIGHT, start: np.ndarray = START_EFFECTOR,
                             samples: int = 120, seed: int = 0, transport_spread: float = 0.0) -> list[Demonstration]:
    """``n`` pick-and-place demonstrations: start → above the pick → down, grasp → up to transport
    height → over to the place → down, release → up. Start (±4 cm) and pick (±4 cm in x, y)
    positions, durations (10–14 s, §6.1.1) and phase timings vary per demonstration; the target
    stays put, as in the thesis's demonstrations. ``transport_spread`` > 0 bows the transports
    sideways (x) by offsets evenly spread over ±transport_spread (a smooth bump peaking half-way),
    so the learned transport leaves room sideways, as a human's varied demonstrations would."""
    if n < 2:
        raise ConfigError(f"synthetic_demonstrations: n: expected at least 2 demonstrations, got {n}")
    rng = np.random.default_rng(seed)
    place = np.asarray(place, dtype=float)
    demos = []
    for k in range(n):
        duration = rng.uniform(10.0, 14.0)
        p0 = np.asarray(start, float) + rng.uniform(-0.04, 0.04, 3)
        pick_k = np.asarray(pick, float) + np.r_[rng.uniform(-0.04, 0.04, 2), 0.0]
        up = np.array([0.0, 0.0, APPROACH])
        lift = np.array([0.0, 0.0, transport_height])
        points = np.stack([p0, pick_k + up, pick_k, pick_k, pick_k + lift, place + lift, place, place, place + up])
        phases = np.array([0.0, 0.2, 0.28, 0.33, 0.43, 0.72, 0.82, 0.87, 1.0])
        phases[1:-1] += rng.uniform(-0.015, 0.015, len(phases) - 2)
        t = np.linspace(0.0, duration, samples)
        effector = _through_waypoints(t / duration, phases, points)
        if transport_spread > 0:
            s_transport = np.clip((t / duration - phases[4]) / (phases[5] - phases[4]), 0.0, 1.0)
            effector[:, 0] += transport_spread * (2.0 * k / (n - 1) - 1.0) * np.sin(np.pi * _min_jerk(s_transport))
        grasped = (t / duration >= phases[3]) & (t / duration < phases[7])
        mug = np.where(grasped[:, None], effector, np.where((t / duration < phases[3])[:, None], pick_k, place))
        demos.append(
            Demonstration(
                t=t,
                effector=Trajectory(position=effector),
                objects={"mug": Trajectory(position=mug), "target": Trajectory(position=place)},
                grasp=grasped.astype(float),
                name=f"demo_{k:02d}",
                metadata={"generator": "dbnimit.bench._scenes.synthetic_demonstrations", "seed": seed},
            )
        )
    return demos


def zora_start_q() -> np.ndarray:
    """Zora's configuration with the effector at :data:`START_EFFECTOR` (DLS IK from zero)."""
    from dbnimit import ik, robots

    chain = robots.load("zora")
    res = ik.solve(chain, START_EFFECTOR)
    return res.q


def _base_showcase(name: str, obstacles: list, description: str, n_demos: int, steps: int, seed: int,
                   transport_spread: float = 0.0) -> Showcase:
    task = pick_and_place_task(steps=steps)
    demos = synthetic_demonstrations(n=n_demos, seed=seed, transport_spread=transport_spread)
    scene = Scene(objects={"mug": PICK, "target": PLACE}, obstacles=obstacles, start_q=zora_start_q())
    return Showcase(name=name, task=task, demos=demos, scene=scene, description=description)


def column_scene(n_demos: int = 6, steps: int = 100, seed: int = 0) -> Showcase:
    """Pick-and-place on Zora with a column of four spheres between pick and place (fig 6.7)."""
    return _base_showcase("column", column_obstacles(), "pick-and-place around a column of 4 spheres (fig 6.7)",
                          n_demos, steps, seed)


U_SHAPE_TRANSPORT_SPREAD = 0.15
"""Sideways spread (m) of the U-shape scene's demonstrated transports: with straight transports the learned
x-σ there is 0.5–1.8 cm, so no plan within 3σ could pass the 18 cm wall and every "successful" plan tunnelled
through it between two slices; with this spread σ_x is ~10 cm there and the way around is within the skill."""


def u_shape_scene(n_demos: int = 6, steps: int = 100, seed: int = 0,
                  transport_spread: float = U_SHAPE_TRANSPORT_SPREAD) -> Showcase:
    """Pick-and-place on Zora with a U-shaped obstacle around the transport path (fig 6.10); the demonstrated
    transports bow sideways by up to ``transport_spread`` m (their mean still runs into the U)."""
    return _base_showcase("ushape", u_shape_obstacles(), "pick-and-place past a U-shaped obstacle (fig 6.10)",
                          n_demos, steps, seed, transport_spread)


def appearing_obstacle_scene(n_demos: int = 6, steps: int = 100, seed: int = 0, appear_at: float = 0.5,
                             radius: float = 0.06) -> Showcase:
    """Pick-and-place on Zora; a sphere appears on the transport path at ``appear_at`` × the skill's
    duration (fig 6.8). ``scene`` is the obstacle-free start, ``events`` holds the changed scene."""
    show = _base_showcase("appearing", [], "pick-and-place; an obstacle appears mid-run (fig 6.8)", n_demos, steps, seed)
    mid = 0.5 * (PICK + PLACE) + np.array([0.0, -0.05, TRANSPORT_HEIGHT])
    later = Scene(objects={"mug": PICK, "target": PLACE}, obstacles=[Sphere(center=mid, radius=radius)],
                  start_q=show.scene.start_q)
    mean_duration = float(np.mean([d.t[-1] - d.t[0] for d in show.demos]))
    show.events.append((appear_at * mean_duration, later))
    return show


@dataclass(frozen=True)
class SimulatorCheck:
    """A trajectory replayed in PyBullet against obstacles: ``collision_free`` when no sampled
    configuration comes closer than 0 to any obstacle; ``min_distance`` the smallest signed
    link–obstacle distance seen (m, capped at the query range); ``colliding`` the sample indices
    in collision (sample k·(between+1) is slice k; the others lie between slices)."""

    collision_free: bool
    min_distance: float
    colliding: tuple[int, ...]
    samples: int


def simulator_check(q: np.ndarray, obstacles: list, robot: str = "zora", between: int = 1,
                    max_distance: float = 0.5) -> SimulatorCheck:
    """Replay joint trajectory ``q`` (L, n) kinematically in ``dbnimit.sim.World(robot)`` with the
    ``obstacles`` added: every slice plus ``between`` linearly interpolated configurations per
    interval, each checked with PyBullet's closest points of the robot's links (the fixed base
    excluded) to every obstacle — an independent check of the planners' sphere model."""
    from dbnimit.sim import World

    q = np.asarray(q, dtype=float)
    if q.ndim != 2 or len(q) < 1:
        raise ConfigError(f"simulator_check: q: expected a joint trajectory (L, n), got shape {q.shape}")
    if between < 0:
        raise ConfigError(f"simulator_check: between: expected an integer >= 0, got {between}")
    fractions = np.arange(between + 1) / (between + 1.0)
    samples = [q[0]] if len(q) == 1 else [
        (1.0 - f) * q[k] + f * q[k + 1] for k in range(len(q) - 1) for f in fractions] + [q[-1]]
    with World(robot=robot, floor=False) as world:
        if world.chain.n != q.shape[1]:
            raise ConfigError(f"simulator_check: q has {q.shape[1]} joints; robot {robot!r} has {world.chain.n}")
        names = world.add_obstacles(obstacles)
        lower, upper = np.asarray(world.chain.lower, float), np.asarray(world.chain.upper, float)
        distances = np.full(len(samples), np.inf)
        for k, qk in enumerate(samples):
            world.set_joint_positions(np.clip(qk, lower, upper))
            for name in names:
                distances[k] = min(distances[k], world.closest_distance(name, max_distance=max_distance))
    colliding = tuple(int(k) for k in np.flatnonzero(distances < 0.0))
    return SimulatorCheck(collision_free=not colliding, min_distance=float(min(distances.min(), max_distance)),
                          colliding=colliding, samples=len(samples))
