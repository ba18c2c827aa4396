"""What a task-space relation is (thesis §5.2.1): one object's pose against the effector's.

The task file declares its relations (:mod:`dbnimit.task` parses them); learning computes them from
demonstrations and a :class:`~dbnimit.scene.Scene` gives each one's reference pose in a new situation, so
the spec lives here, below all three.
"""

from __future__ import annotations

from dataclasses import dataclass

__all__ = ["EFFECTOR", "RelationSpec"]

EFFECTOR = "effector"
"""Reserved object name: a relation (``reference: initial``) to the effector's own start pose."""


@dataclass(frozen=True)
class RelationSpec:
    """A task-space relation between one object and the effector (thesis §5.2.1).

    ``reference``: ``"live"`` (the object's pose at each time step), ``"initial"`` (its pose at the
    start of the demonstration) or a float (its pose that many seconds after the start).
    ``frame``: offsets expressed in the ``"world"`` frame or the ``"object"``'s local frame.
    ``dims``: ``"position"`` or ``"pose"`` (position and relative orientation).
    """

    object: str
    reference: str | float = "live"
    frame: str = "world"
    dims: str = "position"

    @property
    def key(self) -> str:
        """A unique, readable name of this relation, e.g. ``mug@initial/object/pose``."""
        ref = self.reference if isinstance(self.reference, str) else f"{self.reference:g}s"
        return f"{self.object}@{ref}/{self.frame}/{self.dims}"
