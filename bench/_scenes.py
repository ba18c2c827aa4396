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
from dbnimit.scene import Box, Scene, Sphere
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

PICK = np.array([0.5, 0.25, 1.0])
"""Nominal pick position of the mug on Zora's table (m, world frame; the arm's base is at the origin)."""
PLACE = np.array([0.5, -0.25, 1.0])
"""Place position (the target marker)."""
TRANSPORT_HEIGHT = 0.2
"""Height of the transport above the pick/place positions (m)."""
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


def column_obstacles(pick: np.ndarray = PICK, place: np.ndarray = PLACE, radius: float = 0.045,
                     offset: float = 0.06) -> list[Sphere]:
    """A column of four spheres (thesis fig 6.7) half-way between pick and place, ``offset`` m
    beyond the straight transport path (away from the robot, +x), stacked from 2 cm above the
    table height up past the transport height (centres 8 cm apart). The offset keeps the column
    from meeting the path exactly head-on, where a potential field has no sideways push."""
    mid = 0.5 * (np.asarray(pick, float) + np.asarray(place, float)) + np.array([offset, 0.0, 0.0])
    return [Sphere(center=mid + np.array([0.0, 0.0, 0.02 + 0.08 * i]), radius=radius) for i in range(4)]


def u_shape_obstacles(pick: np.ndarray = PICK, place: np.ndarray = PLACE,
                      transport_height: float = TRANSPORT_HEIGHT, back_offset: float = 0.06,
                      depth: float = 0.20) -> list[Box]:
    """A U (thesis fig 6.10) lying in the vertical plane of the transport path, open towards the
    pick: a back wall across the path ``back_offset`` m past the midpoint towards the place, and
    two horizontal plates along the path, 10 cm below and 20 cm above it, reaching ``depth`` m back
    from the wall towards the pick. All parts are 18 cm wide (x) and 3 cm thick. The plates are
    where a U's sides would stand in a drawing; lying flat, they leave room above the path for
    Zora's forearm, which reaches in from the robot's side. The way around is sideways in x."""
    pick, place = np.asarray(pick, float), np.asarray(place, float)
    z = pick[2] + transport_height
    mid_x = 0.5 * (pick[0] + place[0])
    toward_place = np.sign(place[1] - pick[1])
    back_y = pick[1] + toward_place * (0.5 * abs(place[1] - pick[1]) + back_offset)
    half_t, half_w = 0.015, 0.09
    z_lo, z_hi = z - 0.10, z + 0.20
    back = Box(center=[mid_x, back_y + toward_place * half_t, 0.5 * (z_lo + z_hi)],
               half_extents=[half_w, half_t, 0.5 * (z_hi - z_lo) + half_t])
    plate_y = back_y - toward_place * 0.5 * depth
    plates = [Box(center=[mid_x, plate_y, zp], half_extents=[half_w, 0.5 * depth, half_t]) for zp in (z_lo, z_hi)]
    return [back, *plates]


def fitted_u_shape(pick: np.ndarray, place: np.ndarray, transport_height: float = TRANSPORT_HEIGHT,
                   clearance: float = 0.12, depth: float = 0.20) -> list[Box]:
    """:func:`u_shape_obstacles` fitted between a pick and a place closer than the showcase's 50 cm: the back
    wall moves from 6 cm past the midpoint towards it and the plates shorten from ``depth`` so that the U keeps
    ``clearance`` m (Zora's tool spheres reach 5.6 cm from the tip, plus the 4 cm obstacle margin) from both
    positions horizontally as far as the separation allows (below 30 cm the wall is centred and the plates keep
    their 3 cm minimum, ending 5.5 cm from the pick at a 20 cm separation); with the showcase's 20 cm plates and a pick and place 20–48 cm apart the lower plate
    covered the object to pick, 1 cm above its top."""
    pick, place = np.asarray(pick, float), np.asarray(place, float)
    half = 0.5 * abs(place[1] - pick[1])
    back_offset = float(np.clip(half - clearance - 0.03, -0.015, 0.06))  # 3 cm wall; at worst centred
    fitted = float(np.clip(half + back_offset - clearance, 0.03, depth))
    return u_shape_obstacles(pick, place, transport_height, back_offset, fitted)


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
