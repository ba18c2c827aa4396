"""Learning constraints from demonstrations (thesis §5.2, §5.3): ``learn(task, demos) -> Skill``.

Modules: :mod:`.regression` (Nadaraya–Watson kernel regression, optional GP), :mod:`.relations`
(task-space relations, local frames, rotation tangent space), :mod:`.joints` (circular
statistics), :mod:`.skill` (the Skill and its file format), :mod:`.constraints` (its joint and object parts),
:mod:`.checked` (demonstrations checked against a task), :mod:`.pipeline` (align, then learn), :mod:`.update`
(one more demonstration), :mod:`.baseline_mix` (the learned path or a simple baseline, by an inner leave-one-out).
"""

from __future__ import annotations

from .pipeline import learn
from .skill import JointConstraint, ObjectStatistics, RelationConstraint, Skill

__all__ = ["learn", "Skill", "RelationConstraint", "JointConstraint", "ObjectStatistics"]
