"""Figure of one pairwise alignment, after thesis figs 4.3/4.4: the distance matrix with the warping
path (left) and the mapping between the two series drawn as lines between them (right)."""

from __future__ import annotations

import io
import os
from pathlib import Path

import numpy as np

from ..errors import DataError
from ..fileio import atomic_write_bytes
from .dtw import cost_matrix

__all__ = ["plot_alignment"]


def plot_alignment(x: np.ndarray, y: np.ndarray, path: np.ndarray, out_png: str | os.PathLike,
                   title: str | None = None, max_links: int = 80) -> Path:
    """Write a PNG of the Euclidean distance matrix of x (l_x, d) and y (l_y, d) with ``path`` (K, 2)
    and of both series (every dimension, y offset below x) linked along the path; atomic write."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    x = np.asarray(x, dtype=float).reshape(len(x), -1)
    y = np.asarray(y, dtype=float).reshape(len(y), -1)
    path = np.asarray(path, dtype=int)
    if path.ndim != 2 or path.shape[1] != 2 or path.min() < 0 or path[:, 0].max() >= len(x) \
            or path[:, 1].max() >= len(y):
        raise DataError(f"path: expected (K, 2) indices into x ({len(x)}) and y ({len(y)}), got shape {path.shape}")
    C = cost_matrix(x, y, "euclidean")

    fig, (ax_m, ax_s) = plt.subplots(1, 2, figsize=(11, 4.5), gridspec_kw={"width_ratios": [1, 1.4]})
    image = ax_m.imshow(C, origin="lower", cmap="jet", aspect="auto")
    ax_m.plot(path[:, 1], path[:, 0], color="black", linewidth=2)
    ax_m.set_xlabel("y index")
    ax_m.set_ylabel("x index")
    ax_m.set_title("distance matrix and warping path")
    fig.colorbar(image, ax=ax_m, fraction=0.046)

    span = max(np.ptp(np.r_[x.ravel(), y.ravel()]), 1e-12)
    offset = 1.5 * span
    for k in range(x.shape[1]):
        colour = f"C{k % 10}"
        ax_s.plot(np.arange(len(x)), x[:, k], color=colour, label=f"dim {k}")
        ax_s.plot(np.arange(len(y)), y[:, k] - offset, color=colour, linestyle="--")
    links = path[np.unique(np.linspace(0, len(path) - 1, min(max_links, len(path))).astype(int))]
    for i, j in links:
        ax_s.plot([i, j], [x[i, 0], y[j, 0] - offset], color="grey", linewidth=0.5, alpha=0.7)
    ax_s.set_xlabel("sample index")
    ax_s.set_yticks([])
    ax_s.set_title("mapping: x (solid) and y (dashed, offset)")
    ax_s.legend(loc="upper right", fontsize="small")
    if title:
        fig.suptitle(title)
    fig.tight_layout()
    buffer = io.BytesIO()
    fig.savefig(buffer, format="png", dpi=100)
    plt.close(fig)
    return atomic_write_bytes(out_png, buffer.getvalue())
