"""Obstacle layouts of the thesis's reproduction experiments (§6.1.2), relative to a pick and a place.

:func:`column_obstacles` (fig 6.7) and :func:`u_shape_obstacles` (fig 6.10), and
:func:`fitted_u_shape` for a pick and place closer than the showcase's; the ``column`` and
``u_shape`` variants of a task file (:mod:`dbnimit.execution.variants`) and the benchmarks'
showcase scenes build their obstacles with them. Numbers in docs/baselines.md ("Showcase scenes").

A task file's variant numbers are for the task's own robot (its ``robot:``). Placed for another robot
(:func:`variant_obstacles` with ``robot``), a layout keeps its meaning relative to the objects and to that robot's
reach (:func:`robot_reach`): the column stands beyond the path on the side away from the robot's base; every
clearance measured from the tool (the column's offset, the U's clearance to the pick and the place, the clutter's
corridor) grows by how much farther the robot's hand reaches sideways from the tool point than the task robot's
(the horizontal extent of its collision spheres near the tool: Zora 6.3 cm, the Panda 11.2 cm, the xArm 6 9.5 cm),
so the same free room is left between hand and obstacle; and the U's upper plate comes down until the robot's
start configuration (the task's home) keeps the gap the task robot's keeps.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from ..scene import Box, Sphere
from ..errors import ConfigError
from .reach import Reach, robot_reach
from .variants import GENERATORS, Listed

__all__ = ["PICK", "PLACE", "TRANSPORT_HEIGHT", "column_obstacles", "u_shape_obstacles", "fitted_u_shape", "variant_obstacles",
           "MIN_TOP"]

PICK = np.array([0.5, 0.25, 1.0])
"""Nominal pick position of the mug on Zora's table (m, world frame; the arm's base is at the origin)."""
PLACE = np.array([0.5, -0.25, 1.0])
"""Place position (the target marker)."""
TRANSPORT_HEIGHT = 0.2
"""Height of the transport above the pick/place positions (m)."""


def column_obstacles(pick: np.ndarray = PICK, place: np.ndarray = PLACE, radius: float = 0.045,
                     offset: float = 0.06, away: np.ndarray | None = None) -> list[Sphere]:
    """A column of four spheres (thesis fig 6.7) half-way between pick and place, ``offset`` m
    beyond the straight transport path (away from the robot: the horizontal unit vector ``away``,
    default +x, from a base at the origin), stacked from 2 cm above the table height up past the
    transport height (centres 8 cm apart). The offset keeps the column
    from meeting the path exactly head-on, where a potential field has no sideways push."""
    away = np.array([1.0, 0.0, 0.0]) if away is None else np.asarray(away, float)
    mid = 0.5 * (np.asarray(pick, float) + np.asarray(place, float)) + offset * away
    return [Sphere(center=mid + np.array([0.0, 0.0, 0.02 + 0.08 * i]), radius=radius) for i in range(4)]


def u_shape_obstacles(pick: np.ndarray = PICK, place: np.ndarray = PLACE,
                      transport_height: float = TRANSPORT_HEIGHT, back_offset: float = 0.06,
                      depth: float = 0.20, top: float = 0.20) -> list[Box]:
    """A U (thesis fig 6.10) lying in the vertical plane of the transport path, open towards the
    pick: a back wall across the path ``back_offset`` m past the midpoint towards the place, and
    two horizontal plates along the path, 10 cm below and 20 cm above it, reaching ``depth`` m back
    from the wall towards the pick. All parts are 18 cm wide (x) and 3 cm thick. The plates are
    where a U's sides would stand in a drawing; lying flat, they leave room above the path for
    Zora's forearm, which reaches in from the robot's side (``top``: the upper plate's height above the path).
    The way around is sideways in x."""
    pick, place = np.asarray(pick, float), np.asarray(place, float)
    z = pick[2] + transport_height
    mid_x = 0.5 * (pick[0] + place[0])
    toward_place = np.sign(place[1] - pick[1])
    back_y = pick[1] + toward_place * (0.5 * abs(place[1] - pick[1]) + back_offset)
    half_t, half_w = 0.015, 0.09
    z_lo, z_hi = z - 0.10, z + top
    back = Box(center=[mid_x, back_y + toward_place * half_t, 0.5 * (z_lo + z_hi)],
               half_extents=[half_w, half_t, 0.5 * (z_hi - z_lo) + half_t])
    plate_y = back_y - toward_place * 0.5 * depth
    plates = [Box(center=[mid_x, plate_y, zp], half_extents=[half_w, 0.5 * depth, half_t]) for zp in (z_lo, z_hi)]
    return [back, *plates]


def fitted_u_shape(pick: np.ndarray, place: np.ndarray, transport_height: float = TRANSPORT_HEIGHT,
                   clearance: float = 0.12, depth: float = 0.20, top: float = 0.20) -> list[Box]:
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
    return u_shape_obstacles(pick, place, transport_height, back_offset, fitted, top)


MIN_TOP = 0.10
"""m: the lowest the U's upper plate comes down above the path for a robot's home (room for the forearm)."""


def _home_gap(reach: Reach, obstacles: list) -> float:
    """The smallest gap (m) between the robot's spheres at its home and the obstacles."""
    from ..geometry import distances

    return float(np.min(distances(obstacles, reach.home_centers)[0] - reach.home_radii[:, None]))


def _away(a: np.ndarray, b: np.ndarray, base: np.ndarray) -> np.ndarray:
    """The horizontal unit vector perpendicular to a → b pointing away from ``base`` (+x when undefined)."""
    along = np.r_[(b - a)[:2], 0.0]
    along = along / max(np.linalg.norm(along), 1e-12)
    out = np.r_[(0.5 * (a + b) - base)[:2], 0.0]
    out -= out.dot(along) * along
    n = np.linalg.norm(out)
    return out / n if n > 1e-6 else np.array([1.0, 0.0, 0.0])


def _column(a, b, offset: float, radius: float, reach: tuple[Reach, Reach] | None = None) -> list:
    if reach is None:
        return column_obstacles(a, b, radius=radius, offset=offset)
    own, task = reach
    return column_obstacles(a, b, radius=radius, offset=offset + own.sideways - task.sideways,
                            away=_away(a, b, own.base))


def _u_shape(a, b, transport_height: float, clearance: float, depth: float,
             reach: tuple[Reach, Reach] | None = None) -> list:
    if reach is None:
        return fitted_u_shape(a, b, transport_height, clearance=clearance, depth=depth)
    own, task = reach
    wanted = _home_gap(task, fitted_u_shape(a, b, transport_height, clearance=clearance, depth=depth))
    clearance = clearance + own.sideways - task.sideways
    top = 0.20
    boxes = fitted_u_shape(a, b, transport_height, clearance=clearance, depth=depth, top=top)
    for _ in range(8):                      # bring the upper plate down until the home keeps the task robot's gap
        short = wanted - _home_gap(own, boxes)
        if short <= 1e-4 or top <= MIN_TOP:
            break
        top = max(MIN_TOP, top - short - 1e-3)
        boxes = fitted_u_shape(a, b, transport_height, clearance=clearance, depth=depth, top=top)
    return boxes


def _shelf(a, b, table, count: int, corridor: float, approach: float, seed: int,
           reach: tuple[Reach, Reach] | None = None) -> list:
    from .clutter import shelf_clutter

    if reach is not None:
        corridor = corridor + max(0.0, reach[0].sideways - reach[1].sideways)
    return shelf_clutter(a, b, table, count=count, corridor=corridor, approach=approach, seed=seed)


_LAYOUTS = {"column": _column, "u_shape": _u_shape, "shelf_clutter": _shelf}


def variant_obstacles(kind: str, context, params: dict[str, Any], robot: str | None = None) -> list:
    """The obstacles of generator ``kind`` (:data:`dbnimit.execution.variants.GENERATORS`) for ``context``:
    ``from``/``to`` objects moved by their offsets, the generator's defaults for what ``params`` leaves out;
    placed for ``robot`` (default: the task's; module docstring)."""
    generator = GENERATORS[kind]
    if isinstance(generator, Listed):
        return generator.obstacles(getattr(context.spec, "source", None), params)
    values = {k: params.get(k, d) for k, d in generator.params.items()}
    a = context.position(values.pop("from")) + np.asarray(values.pop("from_offset"), float)
    b = context.position(values.pop("to")) + np.asarray(values.pop("to_offset"), float)
    if generator.needs_table:
        table = context.spec.layout.table if context.spec is not None and context.spec.layout is not None else None
        if table is None:
            raise ConfigError(f"variant obstacles: task {context.task!r} has no layout.table to stand clutter on")
        values["table"] = table
    task_robot = context.spec.robot if context.spec is not None else None
    if robot is not None and task_robot is not None and robot != task_robot:
        values["reach"] = (robot_reach(context, robot), robot_reach(context, task_robot))
    return _LAYOUTS[kind](a, b, **values)
