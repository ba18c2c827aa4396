"""The other pieces in the way of one sub-action: obstacles of its plan where they stand when it starts.

While one piece is carried, the others stand where the earlier sub-actions left them (the start pose if not yet
moved, the placed pose if laid: the context :func:`~.reproduce.after_plan` predicts) and must not be swept by the arm
or by the carried piece. Each other piece enters the sub-action's :class:`dbnimit.Scene` as an obstacle of its own
shape (a cylinder, a sphere, a box or a compound's boxes, turned as it stands); the carried piece's spheres count
against them as against every obstacle (:mod:`dbnimit.inference.carried`). A piece the handled one is put on (the
``surface`` of a ``rests_on`` predicate of the task: the saucer under the cup) is a support instead, like the table:
the carried piece comes to rest on it and the hand reaches down to it at the release
(:func:`dbnimit.factors.obstacle.support_free`).
"""

from __future__ import annotations

from typing import Any, Sequence

import numpy as np

from ..scene import Box, Cylinder, Scene, Sphere
from .contacts import rests_on_surfaces

__all__ = ["piece_shapes", "piece_scene"]


def _shapes(context: Any, name: str) -> list:
    """Obstacles covering body ``name`` where it stands in ``context``."""
    from ..execution.contexts import body_pose

    body = context.spec.bodies[name]
    size = context.size(name)
    centre, quat = body_pose(context, name)
    if body.shape == "cylinder":
        return [Cylinder(center=centre, radius=float(size[0]) / 2, half_length=float(size[2]) / 2, orientation=quat)]
    if body.shape == "sphere":
        return [Sphere(center=centre, radius=float(size[0]) / 2)]
    return context.body_boxes(name)


def piece_shapes(context: Any, handled: str, pieces: Sequence[str]) -> tuple[list, list[Box]]:
    """(obstacles, supports) of the sub-action handling ``handled``: every other of ``pieces`` where it stands in
    ``context`` (module docstring); a support is the bounding box of the piece the handled one is put on."""
    from ..execution.contexts import body_pose

    surfaces = rests_on_surfaces(context.spec).get(handled, set())
    obstacles: list = []
    supports: list[Box] = []
    for name in pieces:
        if name == handled:
            continue
        if name in surfaces:
            centre, quat = body_pose(context, name)
            supports.append(Box(center=centre, half_extents=np.asarray(context.size(name), float) / 2,
                                orientation=quat))
        else:
            obstacles.extend(_shapes(context, name))
    return obstacles, supports


def piece_scene(context: Any, handled: str, pieces: Sequence[str], start_q: Any, robot: str | None) -> Scene:
    """The scene of the sub-action handling ``handled`` in ``context``: the context's own scene with the other
    ``pieces`` as obstacles (and supports) where they stand (:func:`piece_shapes`)."""
    scene = context.scene(start_q=start_q, robot=robot)
    obstacles, supports = piece_shapes(context, handled, pieces)
    return Scene(objects=scene.objects, obstacles=[*scene.obstacles, *obstacles], start_q=scene.start_q,
                 supports=[*scene.supports, *supports], arm_obstacles=scene.arm_obstacles)
