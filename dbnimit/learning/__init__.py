"""Learning constraints from demonstrations (thesis §5.2, §5.3): ``learn(task, demos) -> Skill``.

Modules: :mod:`.regression` (Nadaraya–Watson kernel regression, optional GP), :mod:`.relations`
(task-space relations, local frames, rotation tangent space), :mod:`.joints` (circular
statistics), :mod:`.skill` (the Skill and its file format), :mod:`.pipeline` (align, then learn).
"""

from __future__ import annotations

from .pipeline import learn
from .skill import JointConstraint, ObjectStatistics, RelationConstraint, Skill

__all__ = ["learn", "Skill", "RelationConstraint", "JointConstraint", "ObjectStatistics"]
