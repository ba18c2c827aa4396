"""The ``demonstrator`` section of a task file: who demonstrates the task, how often, how it varies.

Either ``script: NAME`` — a scripted HAL demonstrator, a module of :mod:`dbnimit.demonstrator.scripts`
(the thesis tasks') or a plug-in (:mod:`dbnimit.plugins`, kind ``demonstrators``) —
or ``keyframes``: the tool's via points declared in the file (:mod:`dbnimit.demonstrator.keyframes`),
each at a fraction of the task's progress, at a ``position`` in the world or an ``offset`` from an
object (``relative_to``) as that object stands at the start of the demonstration, with the grasp
switched on or off there — or ``subactions``: the keyframes of each sub-action (progress within it), laid
back to back in an order drawn per demonstration that keeps every pair of ``before`` (thesis §7.2: the
saucer always before the cup, the rest in any order). ``demos`` is how many demonstrations a run makes,
``camera`` the camera of rendered HAL demonstrations; for keyframes ``duration`` [s, s] (per sub-action
with ``subactions``), ``time_warp`` (strength < 1 of the human-like pace changes of :mod:`.timewarp`),
``jitter`` (m, per keyframe) and ``rate`` (Hz).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

from ..errors import ConfigError, where
from ..errors import key_text
from . import scripts

__all__ = ["Keyframe", "DemonstratorSpec", "parse_demonstrator", "script_module"]


@dataclass(frozen=True)
class Keyframe:
    """The tool at progress ``at`` ∈ [0, 1]: at ``position`` (world) or at ``offset`` from ``relative_to``
    (an object as it stands at the start; ``start`` = the task's start pose), with ``orientation`` (xyzw,
    default the demonstrator's) and the gripper closed from here on when ``grasp`` is true, opened when false."""

    at: float
    position: tuple[float, ...] | None = None
    relative_to: str | None = None
    offset: tuple[float, ...] = (0.0, 0.0, 0.0)
    orientation: tuple[float, ...] | None = None
    grasp: bool | None = None

    def to_dict(self) -> dict[str, Any]:
        d: dict[str, Any] = {"at": self.at}
        if self.position is not None:
            d["position"] = list(self.position)
        if self.relative_to is not None:
            d["relative_to"] = self.relative_to
            d["offset"] = list(self.offset)
        if self.orientation is not None:
            d["orientation"] = list(self.orientation)
        if self.grasp is not None:
            d["grasp"] = self.grasp
        return d


@dataclass(frozen=True)
class DemonstratorSpec:
    """The parsed ``demonstrator`` section (see the module docstring)."""

    demos: int = 4
    script: str | None = None
    keyframes: tuple[Keyframe, ...] = ()
    orientation: tuple[float, ...] = (1.0, 0.0, 0.0, 0.0)
    duration: tuple[float, float] = (8.0, 12.0)
    time_warp: float = 0.3
    jitter: float = 0.01
    rate: float = 25.0
    camera: dict[str, Any] | None = None
    extra: dict[str, Any] = field(default_factory=dict)
    subactions: tuple[tuple[str, tuple[Keyframe, ...]], ...] = ()
    """(name, keyframes) of each sub-action, in the file's order (empty: one sequence of ``keyframes``)."""
    before: tuple[tuple[str, str], ...] = ()
    """(a, b): sub-action a comes before b in every demonstration."""

    def to_dict(self) -> dict[str, Any]:
        d: dict[str, Any] = {"demos": self.demos}
        if self.script is not None:
            d["script"] = self.script
        else:
            if self.subactions:
                d["subactions"] = {name: [k.to_dict() for k in frames] for name, frames in self.subactions}
                d["before"] = [list(pair) for pair in self.before]
            else:
                d["keyframes"] = [k.to_dict() for k in self.keyframes]
            d.update({"orientation": list(self.orientation),
                      "duration": list(self.duration), "time_warp": self.time_warp, "jitter": self.jitter,
                      "rate": self.rate})
        if self.camera is not None:
            d["camera"] = self.camera
        return d


def _vec(source, value, key, n):
    if not (isinstance(value, (list, tuple)) and len(value) == n and all(
            isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v) for v in value)):
        raise ConfigError(f"{where(source, key)}: expected {n} finite numbers, got {value!r}")
    return tuple(float(v) for v in value)


def _num(source, value, key, low, high):
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not low <= value <= high:
        raise ConfigError(f"{where(source, key)}: expected a number in [{low:g}, {high:g}], got {value!r}")
    return float(value)


def parse_demonstrator(source: str | None, value: Any, objects) -> DemonstratorSpec:
    """The checked ``demonstrator`` section; ``objects`` are the task's ObjectSpecs (for ``relative_to``)."""
    key = "demonstrator"
    allowed = ("demos", "script", "keyframes", "subactions", "before", "orientation", "duration", "time_warp", "jitter",
               "rate", "camera")
    if not isinstance(value, dict):
        raise ConfigError(f"{where(source, key)}: expected a mapping of {', '.join(allowed)}, got {value!r}")
    for k in value:
        if k not in allowed:
            raise ConfigError(f"{where(source, f'{key}.{key_text(k)}')}: unknown key; expected one of {', '.join(allowed)}")
    demos = value.get("demos", 4)
    if isinstance(demos, bool) or not isinstance(demos, int) or not 1 <= demos <= 200:
        raise ConfigError(f"{where(source, f'{key}.demos')}: expected a number of demonstrations in [1, 200], got {demos!r}")
    camera = value.get("camera")
    if camera is not None:
        if not isinstance(camera, dict) or set(camera) - {"eye", "target", "fov"}:
            raise ConfigError(f"{where(source, f'{key}.camera')}: expected {{eye, target, fov}}, got {camera!r}")
        camera = {"eye": list(_vec(source, camera.get("eye"), f"{key}.camera.eye", 3)),
                  "target": list(_vec(source, camera.get("target"), f"{key}.camera.target", 3)),
                  "fov": _num(source, camera.get("fov", 55.0), f"{key}.camera.fov", 1.0, 170.0)}
    script = value.get("script")
    given = [k for k in ("script", "keyframes", "subactions") if k in value]
    if len(given) != 1:
        raise ConfigError(f"{where(source, key)}: expected exactly one of script (a scripted HAL demonstrator: "
                          f"{', '.join(scripts.available())}), keyframes or subactions, "
                          f"got {', '.join(given) or 'none'}")
    if "script" in value:
        if not isinstance(script, str) or script not in scripts.available():
            raise ConfigError(f"{where(source, f'{key}.script')}: expected one of {', '.join(scripts.available())}, "
                              f"got {script!r}")
        extra = [k for k in value if k not in ("demos", "script", "camera")]
        if extra:
            raise ConfigError(f"{where(source, f'{key}.{extra[0]}')}: expected no {extra[0]} beside script "
                              f"(the script draws its own variation)")
        return DemonstratorSpec(demos=demos, script=script, camera=camera)
    names = {o.name for o in objects if o.body is not None} | {"start"}
    frames: tuple[Keyframe, ...] = ()
    subactions: tuple[tuple[str, tuple[Keyframe, ...]], ...] = ()
    if "keyframes" in value:
        frames = _parse_keyframes(source, value["keyframes"], f"{key}.keyframes", names)
    else:
        raw = value["subactions"]
        if not isinstance(raw, dict) or not raw or not all(isinstance(n, str) and n for n in raw):
            raise ConfigError(f"{where(source, f'{key}.subactions')}: expected a mapping of sub-action names to their "
                              f"keyframes, got {raw!r}")
        subactions = tuple((n, _parse_keyframes(source, v, f"{key}.subactions.{n}", names)) for n, v in raw.items())
    before = _parse_before(source, value.get("before", []), f"{key}.before", [n for n, _ in subactions])
    if before and not subactions:
        raise ConfigError(f"{where(source, f'{key}.before')}: expected no before without subactions")
    duration = _vec(source, value.get("duration", [8.0, 12.0]), f"{key}.duration", 2)
    if not 0 < duration[0] <= duration[1]:
        raise ConfigError(f"{where(source, f'{key}.duration')}: expected [shortest, longest] s, 0 < shortest <= longest")
    return DemonstratorSpec(demos=demos, keyframes=frames, subactions=subactions, before=before,
                            orientation=_vec(source, value.get("orientation", [1.0, 0.0, 0.0, 0.0]), f"{key}.orientation", 4),
                            duration=duration,
                            time_warp=_num(source, value.get("time_warp", 0.3), f"{key}.time_warp", 0.0, 0.95),
                            jitter=_num(source, value.get("jitter", 0.01), f"{key}.jitter", 0.0, 0.1),
                            rate=_num(source, value.get("rate", 25.0), f"{key}.rate", 1.0, 1000.0), camera=camera)


def _parse_keyframes(source, raw, key: str, names: set[str]) -> tuple[Keyframe, ...]:
    """The checked keyframes of ``raw`` (a list, progress from 0 to 1); ``names`` the objects they may follow."""
    if not isinstance(raw, list) or len(raw) < 2:
        raise ConfigError(f"{where(source, key)}: expected a list of at least 2 keyframes, got {raw!r}")
    frames: list[Keyframe] = []
    for i, item in enumerate(raw):
        k = f"{key}[{i}]"
        fields = ("at", "position", "relative_to", "offset", "orientation", "grasp")
        if not isinstance(item, dict):
            raise ConfigError(f"{where(source, k)}: expected a mapping of {', '.join(fields)}, got {item!r}")
        for f in item:
            if f not in fields:
                raise ConfigError(f"{where(source, f'{k}.{key_text(f)}')}: unknown key; expected one of {', '.join(fields)}")
        at = _num(source, item.get("at"), f"{k}.at", 0.0, 1.0)
        if frames and at <= frames[-1].at:
            raise ConfigError(f"{where(source, f'{k}.at')}: expected progress after the previous keyframe's "
                              f"{frames[-1].at:g}, got {at:g}")
        if ("position" in item) == ("relative_to" in item):
            raise ConfigError(f"{where(source, k)}: expected exactly one of position (world, m) or relative_to "
                              f"(an object with a body, or 'start')")
        rel = item.get("relative_to")
        if rel is not None and (not isinstance(rel, str) or rel not in names):
            raise ConfigError(f"{where(source, f'{k}.relative_to')}: expected an object with a body or 'start' "
                              f"({', '.join(sorted(names))}), got {rel!r}")
        grasp = item.get("grasp")
        if grasp is not None and not isinstance(grasp, bool):
            raise ConfigError(f"{where(source, f'{k}.grasp')}: expected true (close) or false (open), got {grasp!r}")
        frames.append(Keyframe(at=at, position=_vec(source, item["position"], f"{k}.position", 3) if "position" in item else None,
                               relative_to=rel, offset=_vec(source, item.get("offset", [0, 0, 0]), f"{k}.offset", 3),
                               orientation=_vec(source, item["orientation"], f"{k}.orientation", 4)
                               if "orientation" in item else None, grasp=grasp))
    if frames[0].at != 0.0 or frames[-1].at != 1.0:
        raise ConfigError(f"{where(source, key)}: expected the first keyframe at 0 and the last at 1")
    return tuple(frames)


def _parse_before(source, raw, key: str, names: list[str]) -> tuple[tuple[str, str], ...]:
    """The checked ``before`` pairs [a, b] of sub-actions ``names`` (a before b); a cycle is an error."""
    if not isinstance(raw, list):
        raise ConfigError(f"{where(source, key)}: expected a list of [earlier, later] sub-action pairs, got {raw!r}")
    pairs = []
    for i, pair in enumerate(raw):
        if not (isinstance(pair, list) and len(pair) == 2 and all(p in names for p in pair) and pair[0] != pair[1]):
            raise ConfigError(f"{where(source, f'{key}[{i}]')}: expected [earlier, later], two different sub-actions of "
                              f"{', '.join(names)}, got {pair!r}")
        pairs.append((pair[0], pair[1]))
    import networkx as nx

    if not nx.is_directed_acyclic_graph(nx.DiGraph(pairs)):
        raise ConfigError(f"{where(source, key)}: expected an order without a cycle, got {raw!r}")
    return tuple(pairs)


def script_module(name: str):
    """The scripted HAL demonstrator module of ``name`` (:func:`dbnimit.demonstrator.scripts.get`)."""
    return scripts.get(name)
