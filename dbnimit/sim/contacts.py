"""Distance and collision queries between the robot of a :class:`~dbnimit.sim.World` and its named
bodies (mixed into World)."""

from __future__ import annotations

import numpy as np

__all__ = ["Contacts"]


class Contacts:
    """Signed closest distances and colliding (link, body) pairs. Needs the robot handle's
    ``robot_id``, ``_link_name``, ``_robot_link`` and ``_require_robot``, and the bodies' ``_body``,
    ``_bodies`` and ``held_object`` of the gripper."""

    # ----------------------------------------------------------------- distance queries
    def _links_arg(self, link: str | None) -> list[int]:
        if link is None:
            return [-1] + sorted(i for i in self._link_name if i >= 0)
        return [self._robot_link(link)]

    def link_distances(self, body_name: str, max_distance: float = 1.0) -> dict[str, float]:
        """Signed closest distance (m, negative = penetration) of every robot link to a named body;
        links farther than ``max_distance`` (or without collision geometry) are left out."""
        self._require_robot()
        body = self._body(body_name)
        out: dict[str, float] = {}
        for point in self.client.getClosestPoints(self.robot_id, body.body_id, float(max_distance)):
            link = self._link_name[point[3]]
            out[link] = min(out.get(link, np.inf), float(point[8]))
        return out

    def closest_distance(self, body_name: str, link: str | None = None, max_distance: float = 1.0) -> float:
        """Signed closest distance (m) between the robot (or one ``link``) and a named body; ``inf``
        when nothing is within ``max_distance``."""
        self._require_robot()
        body = self._body(body_name)
        best = np.inf
        if link is None:
            points = self.client.getClosestPoints(self.robot_id, body.body_id, float(max_distance))
        else:
            points = self.client.getClosestPoints(
                self.robot_id, body.body_id, float(max_distance), linkIndexA=self._robot_link(link)
            )
        for point in points:
            best = min(best, float(point[8]))
        return best

    def collisions(self, margin: float = 0.0, include_objects: bool = False) -> list[tuple[str, str]]:
        """(robot link, body) pairs closer than ``margin`` (m): the robot against obstacles, tables and
        the floor (and objects if ``include_objects``). The fixed base link and the held object are never counted."""
        self._require_robot()
        kinds = {"obstacle", "table", "floor"} | ({"object"} if include_objects else set())
        pairs = set()
        for name, body in self._bodies.items():
            if body.kind not in kinds or name == self.held_object:
                continue
            for point in self.client.getClosestPoints(self.robot_id, body.body_id, float(margin)):
                if point[3] != -1 and point[8] < margin:
                    pairs.add((self._link_name[point[3]], name))
        return sorted(pairs)

    def in_collision(self, margin: float = 0.0, include_objects: bool = False) -> bool:
        """True when any robot link (except the fixed base) is within ``margin`` of an obstacle or table
        (see :meth:`collisions`)."""
        return bool(self.collisions(margin, include_objects))

