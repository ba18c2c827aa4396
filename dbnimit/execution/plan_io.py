"""The Plan file: one versioned NPZ (no pickle) with the trajectory, residuals, scores and the grasp.

Arrays: ``t`` (L,), ``q`` (L, n) (absent in point mode), ``effector`` (L, dim),
``effector_orientation`` (L, 4) if any, ``residuals/<label>`` (L,), ``grasp`` (L,) if the skill
has one (``plan.extras["grasp"]``), and ``metadata``: a JSON string with ``format``
("dbnimit.plan"), ``format_version`` (1), method, nll, nll_terms, seconds, success,
min_clearance, time_scale and the JSON-serialisable scalar extras.
"""

from __future__ import annotations

import json
import os
from pathlib import Path

import numpy as np

from ..errors import DataError
from ..fileio import load_npz, save_npz

__all__ = ["save_plan", "load_plan", "PLAN_FORMAT", "PLAN_FORMAT_VERSION"]

PLAN_FORMAT = "dbnimit.plan"
PLAN_FORMAT_VERSION = 1


def _scalar_extras(extras: dict) -> dict:
    out = {}
    for key, value in extras.items():
        if isinstance(value, (bool, int, float, str)) or value is None:
            out[key] = value
        elif isinstance(value, (np.bool_, np.integer, np.floating)):
            out[key] = value.item()
    return out


def save_plan(path: str | os.PathLike, plan) -> Path:
    """Write ``plan`` (a :class:`dbnimit.Plan`) to ``path`` atomically; the grasp comes from ``plan.extras``."""
    arrays: dict[str, np.ndarray] = {"t": np.asarray(plan.t, float), "effector": np.asarray(plan.effector, float)}
    if plan.q is not None:
        arrays["q"] = np.asarray(plan.q, float)
    if plan.effector_orientation is not None:
        arrays["effector_orientation"] = np.asarray(plan.effector_orientation, float)
    for label, values in plan.residuals.items():
        arrays[f"residuals/{label}"] = np.asarray(values, float)
    grasp = plan.extras.get("grasp")
    if grasp is not None:
        arrays["grasp"] = np.asarray(grasp, float)
    meta = {
        "format": PLAN_FORMAT, "format_version": PLAN_FORMAT_VERSION, "method": plan.method,
        "nll": float(plan.nll), "nll_terms": {k: float(v) for k, v in plan.nll_terms.items()},
        "seconds": float(plan.seconds), "success": {k: bool(v) for k, v in plan.success.items()},
        "min_clearance": float(plan.min_clearance), "time_scale": float(plan.time_scale),
        "extras": _scalar_extras({k: v for k, v in plan.extras.items() if k != "grasp"}),
    }
    arrays["metadata"] = np.array(json.dumps(meta))
    return save_npz(path, arrays)


def load_plan(path: str | os.PathLike):
    """Read a Plan written by :func:`save_plan`; a foreign or newer file is a DataError naming the field."""
    from ..reproduction import Plan

    arrays = load_npz(path)
    if "metadata" not in arrays:
        raise DataError(f"{path}: metadata: expected a dbnimit plan file (no metadata field)")
    try:
        meta = json.loads(str(arrays["metadata"]))
    except json.JSONDecodeError as exc:
        raise DataError(f"{path}: metadata: expected JSON ({exc})") from None
    if meta.get("format") != PLAN_FORMAT:
        raise DataError(f"{path}: metadata.format: expected {PLAN_FORMAT!r}, got {meta.get('format')!r}")
    if meta.get("format_version") != PLAN_FORMAT_VERSION:
        raise DataError(f"{path}: metadata.format_version: expected {PLAN_FORMAT_VERSION}, got {meta.get('format_version')!r}")
    for key in ("t", "effector"):
        if key not in arrays:
            raise DataError(f"{path}: {key}: expected the plan's {key} array")
    L = arrays["t"].shape[0]
    for key in ("q", "effector", "effector_orientation", "grasp"):
        if key in arrays and arrays[key].shape[0] != L:
            raise DataError(f"{path}: {key}: expected {L} rows (one per slice), got {arrays[key].shape[0]}")
    extras = dict(meta.get("extras", {}))
    if "grasp" in arrays:
        extras["grasp"] = arrays["grasp"]
    residuals = {k.split("/", 1)[1]: v for k, v in arrays.items() if k.startswith("residuals/")}
    return Plan(method=meta["method"], t=arrays["t"], q=arrays.get("q"), effector=arrays["effector"],
                effector_orientation=arrays.get("effector_orientation"), residuals=residuals, nll=meta["nll"],
                nll_terms=meta["nll_terms"], seconds=meta["seconds"], success=meta["success"],
                min_clearance=meta["min_clearance"], time_scale=meta["time_scale"], extras=extras)
