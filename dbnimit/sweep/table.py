"""The results table of a sweep: JSON (``results``: one record per item, in item order), CSV, a plot."""

from __future__ import annotations

import csv
import io
import json
import math
import os
from pathlib import Path
from typing import Any, Sequence

from ..fileio import atomic_write, atomic_write_bytes

__all__ = ["write_results", "write_csv", "columns", "summarise", "plot_summary", "FORMAT", "VERSION"]

FORMAT = "dbnimit-sweep-results"
VERSION = 1


def columns(records: Sequence[dict]) -> list[str]:
    """Every key of the records, in the order they first appear."""
    out: dict[str, None] = {}
    for r in records:
        out.update(dict.fromkeys(r))
    return list(out)


def _cell(value: Any) -> str:
    if value is None:
        return ""
    if isinstance(value, (dict, list, tuple)):
        return json.dumps(value, separators=(",", ":"))
    if isinstance(value, float):
        return repr(value)
    return str(value)


def write_csv(path: str | os.PathLike, records: Sequence[dict]) -> Path:
    """One row per record, one column per key (nested values as compact JSON), atomically."""
    buffer = io.StringIO()
    names = columns(records)
    writer = csv.writer(buffer, lineterminator="\n")
    writer.writerow(names)
    for r in records:
        writer.writerow([_cell(r.get(k)) for k in names])
    return atomic_write_bytes(path, buffer.getvalue().encode())


def write_results(path: str | os.PathLike, records: Sequence[dict], **header: Any) -> Path:
    """``{"format", "version", **header, "results": [records]}`` as JSON, atomically."""
    doc = {"format": FORMAT, "version": VERSION, **header, "results": list(records)}
    return atomic_write_bytes(path, (json.dumps(doc, indent=1) + "\n").encode())


def summarise(records: Sequence[dict], group_by: Sequence[str], metric: str) -> list[dict]:
    """Per group (distinct values of ``group_by``, in first-seen order): count, mean and standard error of
    ``metric`` over the records that have it (booleans count as 0/1)."""
    groups: dict[tuple, list[float]] = {}
    for r in records:
        key = tuple(r.get(k) for k in group_by)
        value = r.get(metric)
        groups.setdefault(key, [])
        if value is not None and not (isinstance(value, float) and math.isnan(value)):
            groups[key].append(float(value))
    out = []
    for key, values in groups.items():
        n = len(values)
        mean = sum(values) / n if n else float("nan")
        var = sum((v - mean) ** 2 for v in values) / (n - 1) if n > 1 else 0.0
        out.append({**dict(zip(group_by, key)), "n": n, "mean": mean, "stderr": math.sqrt(var / n) if n else float("nan")})
    return out


def plot_summary(path: str | os.PathLike, summary: Sequence[dict], group_by: Sequence[str], metric: str,
                 title: str = "") -> Path:
    """A horizontal bar per group: the mean of ``metric`` with ± one standard error, saved atomically (PNG/SVG/PDF
    by the suffix)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    path = Path(path)
    labels = [" / ".join(str(s.get(k)) for k in group_by) + f"  (n={s['n']})" for s in summary]
    means = [s["mean"] for s in summary]
    errs = [s["stderr"] for s in summary]
    fig, ax = plt.subplots(figsize=(7.5, 0.45 * len(summary) + 1.4))
    y = range(len(summary))
    ax.barh(list(y), means, xerr=errs, color="#4c78a8", ecolor="#333333", capsize=3)
    ax.set_yticks(list(y), labels, fontsize=8)
    ax.invert_yaxis()
    ax.set_xlabel(f"{metric} (mean ± standard error)")
    ax.set_title(title or f"{metric} by {', '.join(group_by)}", fontsize=10)
    ax.grid(axis="x", alpha=0.3)
    fig.tight_layout()
    fmt = path.suffix.lstrip(".").lower() or "png"
    try:
        return atomic_write(path, lambda f: fig.savefig(f, format=fmt, dpi=110))
    finally:
        plt.close(fig)
