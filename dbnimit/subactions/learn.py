"""Each sub-action learned as its own skill from its segments of the demonstrations, and their order.

:func:`subtask` is the task of one sub-action: the task file's relations to the objects it names
(``subactions[].relations``, all when it names none), aligned on the task's signals and its object, with no
success predicates or demonstrator of its own (those are the whole task's). :func:`learn_subactions`
segments every demonstration (:mod:`.segment`), learns each sub-action by the ordinary chain
(:func:`dbnimit.pipeline.skill_from`: retarget, align, learn) on its segments, and the order between them
(:func:`~.order.learn_order`).
"""

from __future__ import annotations

import json
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Sequence

from ..errors import DataError
from .order import TemporalOrder, learn_order
from .segment import segment_demonstration
from .spec import Subaction

__all__ = ["SubactionSkills", "subtask", "learn_subactions", "ORDER_FILE"]

ORDER_FILE = "order.json"
"""The learned order beside the sub-skills in a folder written by :meth:`SubactionSkills.save`."""


def subtask(task, sub: Subaction):
    """The task of sub-action ``sub`` of ``task`` (module docstring), named ``<task>.<sub-action>``."""
    keep = set(sub.relations) or {r.object for r in task.relations}
    relations = tuple(r for r in task.relations if r.object in keep)
    signals = tuple(s for s in task.alignment.signals if s in ("effector", "joints", sub.grasps) or s in keep)
    if sub.grasps not in signals:   # the carried object says where the carry is (thesis §4.2: what is aligned)
        signals += (sub.grasps,)
    return replace(task, name=f"{task.name}.{sub.name}", relations=relations,
                   alignment=replace(task.alignment, signals=signals or ("effector",)),
                   success=None, demonstrator=None, variants=(), subactions=None)


@dataclass
class SubactionSkills:
    """The learned sub-actions of ``task``: a skill per sub-action (``skills``, in first-seen order), the object each
    grasps (``grasps``) and their learned ``order``."""

    task: object
    skills: dict
    grasps: dict
    order: TemporalOrder

    def save(self, folder: str | Path) -> list[Path]:
        """Write ``<task>.<sub-action>.skill.npz`` per sub-action and ``order.json`` (with the objects) into
        ``folder``."""
        from ..fileio import write_json

        folder = Path(folder)
        folder.mkdir(parents=True, exist_ok=True)
        files = [skill.save(folder / f"{skill.task.name}.skill.npz") for skill in self.skills.values()]
        files.append(write_json(folder / ORDER_FILE, {**self.order.to_dict(), "task": self.task.name,
                                                      "grasps": dict(self.grasps)}))
        return files

    @classmethod
    def load(cls, folder: str | Path, task) -> "SubactionSkills":
        """Read what :meth:`save` wrote for ``task`` (DataError naming the missing file)."""
        from ..learning import Skill

        folder = Path(folder)
        path = folder / ORDER_FILE
        if not path.is_file():
            raise DataError(f"{path}: expected the learned order of the sub-actions (written by dbnimit demo)")
        try:
            data = json.loads(path.read_text())
        except (OSError, ValueError) as e:
            raise DataError(f"{path}: expected JSON: {e}") from None
        order = TemporalOrder.from_dict(data, str(path))
        skills = {}
        for name in order.names:
            skill_path = folder / f"{task.name}.{name}.skill.npz"
            if not skill_path.is_file():
                raise DataError(f"{skill_path}: expected the skill of sub-action {name!r}")
            skills[name] = Skill.load(skill_path)
        grasps = data.get("grasps")
        if not isinstance(grasps, dict) or set(grasps) != set(order.names):
            raise DataError(f"{path}: grasps: expected the object of each sub-action {', '.join(order.names)}")
        return cls(task, skills, {str(k): str(v) for k, v in grasps.items()}, order)


def learn_subactions(task, demos: Sequence, progress: bool = False) -> SubactionSkills:
    """Segment ``demos`` (demonstrations of ``task``, a Task with ``subactions``), learn each sub-action's skill on
    its segments and the order between the sub-actions."""
    from ..pipeline import skill_from

    spec = task.subactions
    if spec is None:
        raise DataError(f"{task.source or task.name}: subactions: expected the task's sub-actions (or "
                        f"'from_grasps') to learn them apart")
    if not demos:
        raise DataError("learn_subactions: expected at least one demonstration")
    segmented = [segment_demonstration(d, spec) for d in demos]
    order = learn_order(segmented)
    declared = {s.name: s for s in spec.declared}
    skills, grasps = {}, {}
    for name in order.names:
        segments = [s for segs in segmented for s in segs if s.name == name]
        sub = declared.get(name) or Subaction(name=name, grasps=segments[0].held)
        if len(segments) < 2:
            raise DataError(f"sub-action {name!r}: expected it in at least 2 demonstrations to learn it, got "
                            f"{len(segments)}")
        skills[name] = skill_from(subtask(task, sub), task.name, [s.demo for s in segments], progress)
        grasps[name] = sub.grasps
    return SubactionSkills(task, skills, grasps, order)
