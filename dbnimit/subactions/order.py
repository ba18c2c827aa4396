"""The order between sub-actions as temporal constraints learned from the demonstrations (thesis §7.2).

For every pair (a, b) of sub-actions the demonstrations say whether a always ends before b begins (its
release before b's grasp in every demonstration that has both): then a precedes b, with the gap
``grasp_b − release_a`` (s) as a Gaussian over the demonstrations — a temporal constraint with a mean and
a spread like the spatial ones. Pairs seen in both orders stay free: the result is a partial order (a
networkx DAG), not one sequence, and every order consistent with it (a linear extension) is allowed,
including orders no demonstration showed as a whole.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any, Mapping, Sequence

import networkx as nx
import numpy as np

from ..errors import ConfigError, DataError

__all__ = ["Precedence", "TemporalOrder", "learn_order", "choose_order", "check_order", "nearest_ready"]


@dataclass(frozen=True)
class Precedence:
    """a before b in all ``count`` demonstrations with both; the gap (s) from a's release to b's grasp."""

    gap_mean: float
    gap_std: float
    count: int


@dataclass(frozen=True)
class TemporalOrder:
    """The learned partial order: the sub-action ``names`` (first-seen order), ``before[(a, b)]`` every pair that
    always came in that order, ``duration`` (mean, std) s of each sub-action (grasp to release) and the ``seen``
    orders of the demonstrations."""

    names: tuple[str, ...]
    before: Mapping[tuple[str, str], Precedence] = field(default_factory=dict)
    duration: Mapping[str, tuple[float, float]] = field(default_factory=dict)
    seen: tuple[tuple[str, ...], ...] = ()

    def graph(self, reduced: bool = True) -> nx.DiGraph:
        """The DAG of the precedences (``reduced``: its transitive reduction, the edges a user needs to read)."""
        g = nx.DiGraph()
        g.add_nodes_from(self.names)
        g.add_edges_from(self.before)
        return nx.transitive_reduction(g) if reduced else g

    def violations(self, order: Sequence[str]) -> list[tuple[str, str]]:
        """The learned precedences (a, b) that ``order`` breaks (b before a)."""
        at = {n: k for k, n in enumerate(order)}
        return [(a, b) for a, b in self.before if a in at and b in at and at[a] > at[b]]

    def allows(self, order: Sequence[str]) -> bool:
        """True when ``order`` holds every sub-action once and keeps every learned precedence."""
        return sorted(order) == sorted(self.names) and not self.violations(order)

    def orders(self) -> list[tuple[str, ...]]:
        """Every order the partial order allows (its linear extensions)."""
        return [tuple(o) for o in nx.all_topological_sorts(self.graph(reduced=False))]

    def unseen(self) -> list[tuple[str, ...]]:
        """The allowed orders no demonstration showed as a whole."""
        return [o for o in self.orders() if o not in set(self.seen)]

    def to_dict(self) -> dict[str, Any]:
        """Plain data (JSON) that :meth:`from_dict` reads back."""
        return {"format": "dbnimit.temporal_order", "format_version": 1, "names": list(self.names),
                "before": [{"first": a, "then": b, "gap_mean_s": p.gap_mean, "gap_std_s": p.gap_std, "count": p.count}
                           for (a, b), p in self.before.items()],
                "duration": {n: {"mean_s": m, "std_s": s} for n, (m, s) in self.duration.items()},
                "seen": [list(o) for o in self.seen]}

    @classmethod
    def from_dict(cls, d: Any, source: str = "<order>") -> "TemporalOrder":
        """The order :meth:`to_dict` wrote (DataError naming ``source`` on anything else)."""
        try:
            if d.get("format") != "dbnimit.temporal_order" or d.get("format_version") != 1:
                raise DataError(f"{source}: format: expected dbnimit.temporal_order version 1, got "
                                f"{d.get('format')!r} version {d.get('format_version')!r}")
            names = tuple(str(n) for n in d["names"])
            before = {(str(e["first"]), str(e["then"])): Precedence(float(e["gap_mean_s"]), float(e["gap_std_s"]),
                                                                     int(e["count"])) for e in d["before"]}
            duration = {str(n): (float(v["mean_s"]), float(v["std_s"])) for n, v in d["duration"].items()}
            seen = tuple(tuple(str(n) for n in o) for o in d["seen"])
        except (AttributeError, KeyError, TypeError, ValueError) as e:
            raise DataError(f"{source}: expected a temporal order (names, before, duration, seen): {e}") from None
        return cls(names, before, duration, seen)


def learn_order(segmented: Sequence[Sequence]) -> TemporalOrder:
    """The partial order of the sub-actions of every demonstration (one list of :class:`~.segment.Segment` per
    demonstration, in its order): a before b when a's release came before b's grasp in every demonstration
    that has both (and at least one has)."""
    if not segmented:
        raise DataError("learn_order: expected the segments of at least one demonstration")
    names: list[str] = []
    for segs in segmented:
        names += [s.name for s in segs if s.name not in names]
    gaps: dict[tuple[str, str], list[float]] = {}
    broken: set[tuple[str, str]] = set()
    durations: dict[str, list[float]] = {n: [] for n in names}
    for segs in segmented:
        by = {s.name: s for s in segs}
        for s in segs:
            durations[s.name].append(s.release_time - s.grasp_time)
        for a in by:
            for b in by:
                if a == b:
                    continue
                if by[a].release_time <= by[b].grasp_time:
                    gaps.setdefault((a, b), []).append(by[b].grasp_time - by[a].release_time)
                else:
                    broken.add((a, b))
    before = {pair: Precedence(float(np.mean(g)), float(np.std(g)), len(g)) for pair, g in gaps.items()
              if pair not in broken}
    duration = {n: (float(np.mean(v)), float(np.std(v))) for n, v in durations.items()}
    return TemporalOrder(tuple(names), before, duration, tuple(tuple(s.name for s in segs) for segs in segmented))


def check_order(order: TemporalOrder, given: Sequence[str]) -> list[str]:
    """``given`` as a list when it holds every sub-action once and keeps the learned precedences; else a ConfigError
    naming the pair it breaks and the allowed orders."""
    given = list(given)
    if sorted(given) != sorted(order.names):
        raise ConfigError(f"--order: expected each of the sub-actions {', '.join(order.names)} once, "
                          f"got {', '.join(given)}")
    broken = order.violations(given)
    if broken:
        a, b = broken[0]
        raise ConfigError(f"--order: {b!r} before {a!r} breaks the learned order: {a} came before {b} in every "
                          f"demonstration; allowed orders: {'; '.join(', '.join(o) for o in order.orders())}")
    return given


def nearest_ready(order: TemporalOrder, done: Sequence[str], positions: Mapping[str, np.ndarray],
                  tool: np.ndarray) -> str:
    """Of the sub-actions not ``done`` whose learned predecessors all are, the one whose object (``positions``:
    sub-action -> where its object stands) is nearest ``tool``."""
    ready = [n for n in order.names if n not in done and all(a in done for a, b in order.before if b == n)]
    if not ready:
        raise DataError(f"the learned order leaves no sub-action to do after {', '.join(done) or 'none'}")
    return min(ready, key=lambda n: float(np.linalg.norm(np.asarray(positions[n], float) - np.asarray(tool, float))))


def choose_order(order: TemporalOrder, positions: Mapping[str, np.ndarray], start: np.ndarray,
                 given: Sequence[str] | None = None, ends: Mapping[str, np.ndarray] | None = None) -> list[str]:
    """The order to reproduce in: ``given`` (checked by :func:`check_order`), else nearest first
    (:func:`nearest_ready`), the tool at ``start`` first and then where the last sub-action ended (``ends``:
    sub-action -> where its release leaves the tool; default where its object stood)."""
    if given is not None:
        return check_order(order, given)
    ends = dict(positions if ends is None else ends)
    done: list[str] = []
    tool = np.asarray(start, float)
    while len(done) < len(order.names):
        pick = nearest_ready(order, done, positions, tool)
        done.append(pick)
        tool = np.asarray(ends.get(pick, positions[pick]), float)
    return done
