"""Helpers the example scripts share: the output folder, saving a figure, a skill from the HAL demonstrator."""

from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")


def save_figure(fig, path: Path) -> Path:
    """Save a matplotlib figure atomically (no half-written PNG if the script is stopped)."""
    import matplotlib.pyplot as plt

    from dbnimit.fileio import atomic_write

    atomic_write(path, lambda f: fig.savefig(f, format=path.suffix.lstrip(".") or "png", dpi=110))
    plt.close(fig)
    print(f"wrote {path}")
    return path


def hal_skill(task_name: str, demos: int, seed: int = 0):
    """The skill of ``task_name`` learned from ``demos`` ground-truth runs of the simulated HAL demonstrator,
    retargeted to Zora's tool (the chain of ``dbnimit demo``, without rendering)."""
    from dbnimit import pipeline, tasks
    from dbnimit.task import Task

    runs = pipeline.demonstrate_stage(task_name, demos, seed, progress=False)
    return pipeline.skill_from(Task.load(tasks.path(task_name)), task_name, [r.truth for r in runs], progress=False)


def transport_slice(skill, after: int = 0) -> int:
    """The slice halfway through the carry (the skill's learned grasp >= 0.5) at or after slice ``after``."""
    import numpy as np

    held = np.flatnonzero(np.asarray(skill.grasp) >= 0.5)
    held = held[held >= after]
    return int(held[len(held) // 2])
