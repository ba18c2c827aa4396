"""The plan's verdict measured as a classifier of the simulator's outcome (shared by the task benches).

Every run counts, successes and failures alike: a flag counted only among the successes can be made true by
excusing everything. A run is a pair (verdict, success): the plan's own verdict (:func:`dbnimit.reproduction.verdict`:
every flag of ``plan.success``) and whether the task succeeded in PyBullet. A refused scene counts as verdict
failure and simulator failure (nothing was run).
"""

from __future__ import annotations

from typing import Any, Iterable

__all__ = ["KEYS", "confusion", "total", "confusion_cells", "CONFUSION_HEADER"]

KEYS = ("verdict_true_success", "verdict_false_success", "verdict_false_failure", "verdict_true_failure")
"""JSON keys: verdict success & simulator success; verdict success & simulator failure; verdict failure & simulator
success; verdict failure & simulator failure."""

CONFUSION_HEADER = "verdict ✓ sim ✓ | verdict ✓ sim ✗ | verdict ✗ sim ✓ | verdict ✗ sim ✗"


def confusion(runs: Iterable[dict[str, Any]]) -> dict[str, int]:
    """The four counts over records with boolean ``verdict`` and ``success`` (a missing verdict is a failure)."""
    out = dict.fromkeys(KEYS, 0)
    for r in runs:
        said, did = bool(r.get("verdict", False)), bool(r.get("success", False))
        key = ("verdict_true_success" if did else "verdict_false_success") if said else \
            ("verdict_false_failure" if did else "verdict_true_failure")
        out[key] += 1
    return out


def total(counts: Iterable[dict[str, Any]]) -> dict[str, int]:
    """The four counts summed over records that carry them (per-variant rows)."""
    out = dict.fromkeys(KEYS, 0)
    for c in counts:
        for k in KEYS:
            out[k] += int(c[k])
    return out


def confusion_cells(counts: dict[str, int]) -> list[str]:
    """The four counts as table cells, in :data:`KEYS` order."""
    return [str(counts[k]) for k in KEYS]
