"""``dbnimit plot SKILL [--out DIR]``: one PNG per constraint, mean ± 2σ over time over the demos.

The look of thesis figs 6.2, 6.3 and 6.12: the aligned demonstrations as grey lines, the learned
mean as a line and the ±2σ band shaded, one panel per dimension.
"""

from __future__ import annotations

import argparse
import re
from pathlib import Path

import numpy as np

NAME = "plot"
HELP = "Plot a skill's constraints (mean ± 2 sigma over the demonstrations) as PNGs."


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("skill", type=Path, help="skill file written by dbnimit learn")
    parser.add_argument("--out", type=Path, default=Path("."), help="output folder (default: %(default)s)")
    parser.add_argument("--overwrite", action="store_true",
                        help="replace the plots an earlier run left in --out (default: refuse to mix them)")


PLOT_RESULTS = ("relation_*.png", "joints.png", "grasp.png")
"""Files ``dbnimit plot`` writes (an earlier run's are replaced only with --overwrite)."""


def _dimension_labels(kind: str, dim: int, dims: str) -> list[str]:
    axes = ["x", "y", "z"][:dim]
    if kind != "relation" or dims == "position":
        return axes
    return axes + (["angle"] if dim == 2 else ["rx", "ry", "rz"])


def plot_constraint(path: Path, title: str, seconds: np.ndarray, mean: np.ndarray, var: np.ndarray,
                    demos: np.ndarray | None, labels: list[str]) -> Path:
    """Write one PNG: a panel per dimension with grey demo lines, the mean and the ±2σ band."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from ..fileio import atomic_write

    d = mean.shape[1]
    fig, axes = plt.subplots(d, 1, figsize=(7, 1.9 * d + 0.6), sharex=True, squeeze=False)
    for k, ax in enumerate(axes[:, 0]):
        if demos is not None:
            for demo in demos:
                ax.plot(seconds, demo[:, k], color="0.65", lw=0.8)
        sigma = np.sqrt(np.where(np.isfinite(var[:, k]), var[:, k], np.nan))
        ax.fill_between(seconds, mean[:, k] - 2 * sigma, mean[:, k] + 2 * sigma, color="tab:blue", alpha=0.25,
                        lw=0, label="±2σ")
        ax.plot(seconds, mean[:, k], color="tab:blue", lw=1.6, label="mean")
        ax.set_ylabel(labels[k] if k < len(labels) else f"dim {k}")
    axes[0, 0].set_title(title)
    axes[0, 0].legend(loc="best", fontsize="small")
    axes[-1, 0].set_xlabel("time [s]")
    fig.tight_layout()
    atomic_write(path, lambda f: fig.savefig(f, format="png", dpi=110))
    plt.close(fig)
    return path


def plot_skill(skill, out: Path) -> list[Path]:
    """PNGs of every constraint of ``skill`` in ``out`` (relations, joints, grasp); returns their paths."""
    seconds = skill.seconds
    written = []
    for rel in skill.relations:
        name = re.sub(r"[^A-Za-z0-9_.-]+", "_", rel.key)
        written.append(plot_constraint(out / f"relation_{name}.png", f"relation {rel.key}", seconds, rel.mean,
                                       rel.var, rel.demos, _dimension_labels("relation", rel.dim, rel.dims)))
    if skill.joints is not None:
        n = skill.joints.mean.shape[1]
        written.append(plot_constraint(out / "joints.png", "joint constraints", seconds, skill.joints.mean,
                                       skill.joints.var, skill.joints.demos, [f"q{i}" for i in range(n)]))
    if skill.grasp is not None:
        demos = None if skill.grasp_demos is None else skill.grasp_demos[:, :, None]
        written.append(plot_constraint(out / "grasp.png", "grasp (probability closed)", seconds,
                                       skill.grasp[:, None], np.zeros((skill.steps, 1)), demos, ["closed"]))
    return written


def run(args: argparse.Namespace) -> int:
    from ..fileio import check_output_dir, remove_results
    from ..learning import Skill

    check_output_dir(args.out, "--out", PLOT_RESULTS, overwrite=args.overwrite)
    skill = Skill.load(args.skill)
    remove_results(args.out, PLOT_RESULTS)
    for path in plot_skill(skill, args.out):
        print(path)
    return 0
