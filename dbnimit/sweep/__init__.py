"""Parallel sweeps: many independent items (contexts × methods × settings) on local processes or Ray.

``items = make_items([...], base_seed)``; ``records = run_items(fn, items, shared, workers=N, ray=None,
journal="out/items.jsonl")``: one record per item, in item order, identical for any worker count and
engine (each item seeded from its key), streamed to the journal so an interrupted sweep resumes.
:mod:`dbnimit.sweep.spec` reads a sweep file (``dbnimit sweep SPEC.yaml``); docs/sweeps.md has the
Ray cluster recipe and the measured scaling.
"""

from __future__ import annotations

from .engines import call_item
from .items import Item, item_seed, make_items, seeded
from .journal import Journal
from .options import add_parallel_arguments, parallel_kwargs
from .runner import default_workers, engine_name, journal_path, run_items
from .table import plot_summary, summarise, write_csv, write_results

__all__ = ["Item", "Journal", "add_parallel_arguments", "call_item", "default_workers", "engine_name",
           "item_seed", "journal_path", "make_items", "parallel_kwargs", "plot_summary", "run_items", "seeded",
           "summarise", "write_csv", "write_results"]
