"""Sweep items: one unit of work each (a context × method × setting), with a seed of its own.

A sweep's result must not depend on how many workers ran it or in which order they finished, so
every random draw an item makes is seeded from the item alone: :func:`item_seed` hashes the sweep's
base seed with the item's key (never a running counter), and :func:`seeded` seeds NumPy's and
Python's global generators with it before the item runs.
"""

from __future__ import annotations

import hashlib
import json
import random
from dataclasses import dataclass, field
from typing import Any, Mapping, Sequence

import numpy as np

from ..errors import ConfigError

__all__ = ["Item", "item_seed", "make_items", "seeded", "fingerprint", "plain"]


def item_seed(base_seed: int, key: str) -> int:
    """A 32-bit seed that depends only on ``base_seed`` and ``key`` (SHA-256 of both)."""
    digest = hashlib.sha256(f"{int(base_seed)}\x00{key}".encode()).digest()
    return int.from_bytes(digest[:4], "little")


def plain(value: Any) -> Any:
    """``value`` as JSON-ready Python (tuples to lists, NumPy scalars to floats/ints)."""
    if isinstance(value, Mapping):
        return {str(k): plain(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [plain(v) for v in value]
    if isinstance(value, np.generic):
        return value.item()
    return value


def fingerprint(params: Mapping[str, Any], seed: int) -> str:
    """A short hash of an item's parameters and seed: a resumed sweep reuses a journal record only when
    the item it was computed for had the same fingerprint."""
    text = json.dumps({"params": plain(params), "seed": int(seed)}, sort_keys=True, separators=(",", ":"))
    return hashlib.sha256(text.encode()).hexdigest()[:16]


@dataclass(frozen=True)
class Item:
    """One unit of work: a unique ``key``, its JSON-ready ``params`` and its own ``seed``.

    ``index`` is the item's place in the sweep: the results come back in this order whatever order
    the workers finish in.
    """

    index: int
    key: str
    params: Mapping[str, Any] = field(default_factory=dict)
    seed: int = 0

    @property
    def fingerprint(self) -> str:
        """See :func:`fingerprint`."""
        return fingerprint(self.params, self.seed)


def make_items(params: Sequence[Mapping[str, Any]], base_seed: int = 0, keys: Sequence[str] | None = None) -> list[Item]:
    """Items in the given order; keys default to ``"name=value/..."`` of each item's parameters.

    Raises :class:`~dbnimit.errors.ConfigError` when two items share a key (their journal records would
    be confused on resume).
    """
    items, seen = [], {}
    for i, p in enumerate(params):
        p = plain(dict(p))
        key = keys[i] if keys is not None else "/".join(f"{k}={p[k]}" for k in p)
        if key in seen:
            raise ConfigError(f"sweep items: key {key!r} of item {i} repeats item {seen[key]}; expected unique keys")
        seen[key] = i
        items.append(Item(index=i, key=key, params=p, seed=item_seed(base_seed, key)))
    return items


class seeded:
    """Context manager: NumPy's and Python's global random generators seeded with ``seed``, restored after."""

    def __init__(self, seed: int) -> None:
        self.seed = int(seed)

    def __enter__(self) -> "seeded":
        self._np, self._py = np.random.get_state(), random.getstate()
        np.random.seed(self.seed)
        random.seed(self.seed)
        return self

    def __exit__(self, *exc: object) -> None:
        np.random.set_state(self._np)
        random.setstate(self._py)
