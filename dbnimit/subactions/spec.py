"""The ``subactions`` section of a task file: which sub-actions the task is made of, or "find them".

Either a list of ``{name, grasps, relations}`` — the sub-action ``name`` is the grasp and release of the
object ``grasps``; ``relations`` names the objects whose relations of the task file its skill keeps
(default: all) — or ``from_grasps``: one sub-action per object the demonstrations grasp, named after it,
keeping every relation (the learned variances then say which matter, thesis §5.2).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

from ..errors import ConfigError, where

__all__ = ["Subaction", "SubactionsSpec", "parse_subactions", "FROM_GRASPS"]

FROM_GRASPS = "from_grasps"


@dataclass(frozen=True)
class Subaction:
    """One sub-action: ``name``, the object it ``grasps`` and the objects of the relations its skill keeps
    (empty: all the task's)."""

    name: str
    grasps: str
    relations: tuple[str, ...] = ()


@dataclass(frozen=True)
class SubactionsSpec:
    """The parsed section: the ``declared`` sub-actions, empty when they are found from the grasps."""

    declared: tuple[Subaction, ...] = ()

    @property
    def found(self) -> bool:
        """True when the sub-actions are found from the demonstrations (one per grasped object)."""
        return not self.declared

    def by_object(self) -> dict[str, Subaction]:
        """Grasped object -> its declared sub-action."""
        return {s.grasps: s for s in self.declared}

    def to_data(self) -> Any:
        """What :func:`parse_subactions` reads back (a task file's section)."""
        if self.found:
            return FROM_GRASPS
        return [{"name": s.name, "grasps": s.grasps, **({"relations": list(s.relations)} if s.relations else {})}
                for s in self.declared]


def parse_subactions(source: str | None, value: Any, objects, relations) -> SubactionsSpec:
    """The checked section; ``objects`` the task's ObjectSpecs, ``relations`` its RelationSpecs."""
    key = "subactions"
    if value == FROM_GRASPS:
        return SubactionsSpec()
    if not isinstance(value, list) or not value:
        raise ConfigError(f"{where(source, key)}: expected {FROM_GRASPS!r} or a list of {{name, grasps, relations}}, "
                          f"got {value!r}")
    graspable = {o.name for o in objects if o.body is not None and o.body.graspable}
    related = {r.object for r in relations}
    out: list[Subaction] = []
    for i, item in enumerate(value):
        k = f"{key}[{i}]"
        if not isinstance(item, dict) or set(item) - {"name", "grasps", "relations"} or "grasps" not in item:
            raise ConfigError(f"{where(source, k)}: expected a mapping of name, grasps (an object) and relations "
                              f"(objects), got {item!r}")
        grasps = item["grasps"]
        if grasps not in graspable:
            raise ConfigError(f"{where(source, f'{k}.grasps')}: expected a graspable object "
                              f"({', '.join(sorted(graspable)) or 'none is'}), got {grasps!r}")
        name = item.get("name", grasps)
        if not isinstance(name, str) or not name or name in {s.name for s in out}:
            raise ConfigError(f"{where(source, f'{k}.name')}: expected a new sub-action name, got {name!r}")
        if grasps in {s.grasps for s in out}:
            raise ConfigError(f"{where(source, f'{k}.grasps')}: expected each object grasped by one sub-action, "
                              f"{grasps!r} is grasped by {[s.name for s in out if s.grasps == grasps][0]!r} already")
        rel = item.get("relations", [])
        if not isinstance(rel, list) or not all(r in related for r in rel) or (rel and not set(rel) & related):
            raise ConfigError(f"{where(source, f'{k}.relations')}: expected objects of the task's relations "
                              f"({', '.join(sorted(related))}), got {rel!r}")
        out.append(Subaction(name=name, grasps=grasps, relations=tuple(rel)))
    return SubactionsSpec(tuple(out))
