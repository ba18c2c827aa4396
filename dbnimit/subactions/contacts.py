"""What a run of sub-actions touched that it should not have: the other pieces, by the arm or by the piece it carries.

While sub-action X runs (its slices of the joined plan, ``plan.extras["subactions"]``, in execution time by
``Execution.slice_times``), the robot touching any piece but X's own object, and the piece X carries touching any
other piece but the one it is put on (the ``surface`` of a ``rests_on`` predicate of the task about X's object: the
cup comes down onto the saucer), is a contact. The distances are PyBullet's closest points the executor logs
(``Execution.body_distance``: robot to body; ``carried_distance``: the held object to body).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Iterator, Mapping

import numpy as np

__all__ = ["PieceContact", "piece_contacts", "closest_approach", "rests_on_surfaces"]


@dataclass(frozen=True)
class PieceContact:
    """During sub-action ``subaction`` the ``by`` ("arm" or the carried object's name) came ``depth`` m into
    ``piece`` (≥ 0; 0: touching), first at ``time`` s of the execution."""

    subaction: str
    by: str
    piece: str
    depth: float
    time: float

    def to_dict(self) -> dict[str, Any]:
        """Plain data (a bench record)."""
        return {"subaction": self.subaction, "by": self.by, "piece": self.piece, "depth_mm": round(1e3 * self.depth, 2),
                "time_s": round(self.time, 3)}


def rests_on_surfaces(task: Any) -> dict[str, set[str]]:
    """Object -> the bodies the task's ``rests_on`` predicates put it on (the table included)."""
    from ..predicates import named

    out: dict[str, set[str]] = {}
    for p in named(getattr(getattr(task, "success", None), "tree", None), "rests_on"):
        out.setdefault(str(p["object"]), set()).add(str(p["surface"]))
    return out


def _approaches(execution: Any, plan: Any, grasps: Mapping[str, str], task: Any
                ) -> Iterator[tuple[str, str, str, np.ndarray, np.ndarray]]:
    """(sub-action, by, piece, distances (N,), times (N,)) over the samples of each sub-action, for the pairs the
    module docstring counts."""
    spans = plan.extras.get("subactions") or []
    times = np.asarray(getattr(execution, "slice_times", None), float)
    t = np.asarray(execution.t, float)
    pieces = set(grasps.values())
    surfaces = rests_on_surfaces(task)
    for k, span in enumerate(spans):
        name, own = span["name"], grasps.get(span["name"])
        start = 0.0 if k == 0 else times[span["first"] - 1]
        stop = times[span["last"]] if k < len(spans) - 1 else np.inf
        if not np.isfinite(start):
            continue
        during = (t >= start) & (t <= stop)
        for piece in sorted(pieces - {own}):
            for by, logged in (("arm", execution.body_distance), (own, execution.carried_distance)):
                if by == own and piece in surfaces.get(own, set()):
                    continue
                d = np.asarray(logged.get(piece, ()), float)
                if d.shape == t.shape:
                    yield name, "arm" if by == "arm" else str(by), piece, d[during], t[during]


def piece_contacts(execution: Any, plan: Any, grasps: Mapping[str, str], task: Any = None) -> list[PieceContact]:
    """The contacts of module docstring in ``execution`` of the joined ``plan`` (``grasps``: sub-action -> its object;
    ``task``: whose ``rests_on`` predicates name what a carried piece may touch)."""
    out: list[PieceContact] = []
    for name, by, piece, d, t in _approaches(execution, plan, grasps, task):
        hit = np.flatnonzero(d <= 0.0)
        if len(hit):
            out.append(PieceContact(name, by, piece, float(-d[hit].min()), float(t[hit[0]])))
    return out


def closest_approach(execution: Any, plan: Any, grasps: Mapping[str, str], task: Any = None) -> dict[str, float]:
    """The least distance (m) over the pairs :func:`piece_contacts` counts: ``arm`` (the robot to another piece) and
    ``carried`` (the carried piece to another); +inf where none came within the logger's reach (0.3 m)."""
    out = {"arm": np.inf, "carried": np.inf}
    for _, by, _, d, _ in _approaches(execution, plan, grasps, task):
        key = "arm" if by == "arm" else "carried"
        if d.size:
            out[key] = min(out[key], float(np.min(d)))
    return out
