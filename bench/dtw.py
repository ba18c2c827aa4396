"""``dbnimit bench dtw``: speed of the vectorised DTW against a plain-Python double loop, and of the
multiple alignment, on 8 synthetic 3-D demonstrations of 300 frames (time-warped copies of one
motion). Every speed is a ratio against the loop measured in the same process."""

from __future__ import annotations

import argparse
import time
from typing import Callable
from unittest import mock

import numpy as np

NAME = "dtw"
HELP = "DTW accumulation: row-scan numpy vs anti-diagonal wavefront vs Python loop; tree alignment of 8x300 demos."


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--demos", type=int, default=8, help="number of demonstrations (default: %(default)s)")
    parser.add_argument("--frames", type=int, default=300, help="frames per demonstration (default: %(default)s)")
    parser.add_argument("--repeat", type=int, default=3, help="best of N runs (default: %(default)s)")
    parser.add_argument("--seed", type=int, default=0)


def synthetic_demos(n: int, frames: int, seed: int = 0):
    """n time-warped copies (speed 1 ± 0.6) of one 3-D motion, ``frames`` samples each, with noise."""
    from dbnimit.demonstration import Demonstration, Trajectory

    rng = np.random.default_rng(seed)
    u = np.linspace(0.0, 1.0, frames)
    demos = []
    for k in range(n):
        s = u + 0.6 * np.sin(np.pi * u) * rng.uniform(-1, 1) / np.pi
        p = np.c_[np.sin(3 * s), np.cos(5 * s), 2 * s + 0.3 * np.sin(9 * s)] + rng.normal(0, 0.005, (frames, 3))
        demos.append(Demonstration(rng.uniform(2, 4) * u, effector=Trajectory(p), name=f"demo_{k:02d}"))
    return demos


def accumulated_cost_wavefront(C: np.ndarray) -> np.ndarray:
    """γ of slope weighting (d) computed anti-diagonal by anti-diagonal (vectorised within each one)."""
    lx, ly = C.shape
    G = np.full((lx + 1, ly + 1), np.inf)       # padded: G[i+1, j+1] = γ(i, j)
    G[0, 0] = 0.0
    for k in range(lx + ly - 1):
        i = np.arange(max(0, k - ly + 1), min(lx, k + 1))
        j = k - i
        c = C[i, j]
        G[i + 1, j + 1] = np.minimum(np.minimum(G[i, j + 1] + c, G[i + 1, j] + c), G[i, j] + 2.0 * c)
    return G[1:, 1:]


def _best_time(fn: Callable[[], object], repeat: int) -> float:
    best = np.inf
    for _ in range(repeat):
        start = time.perf_counter()
        fn()
        best = min(best, time.perf_counter() - start)
    return best


def run(args: argparse.Namespace) -> int:
    from dbnimit import align

    demos = synthetic_demos(args.demos, args.frames, args.seed)
    x, y = demos[0].effector.position, demos[1].effector.position
    C = align.cost_matrix(x, y)
    reference = align.accumulated_cost_loop(C)
    for fn in (align.accumulated_cost, accumulated_cost_wavefront):
        np.testing.assert_allclose(fn(C), reference, rtol=1e-12)
    from dbnimit.align import multiple

    def tree_with_loop(method: str):
        with mock.patch.object(multiple, "accumulated_cost", align.accumulated_cost_loop):
            return align.align_demonstrations(demos, method=method)

    n = args.demos
    groups = [
        ("one pair, accumulation only", [
            ("Python double loop (baseline)", lambda: align.accumulated_cost_loop(C)),
            ("numpy row scan (dbnimit)", lambda: align.accumulated_cost(C)),
            ("numpy anti-diagonal wavefront", lambda: accumulated_cost_wavefront(C)),
            ("numpy row scan, band 0.1", lambda: align.accumulated_cost(C, band=0.1)),
        ]),
        ("one pair, dtw() = cost + accumulation + backtrack", [
            ("with the Python loop (baseline)", lambda: mock_dtw(x, y)),
            ("dbnimit", lambda: align.dtw(x, y)),
        ]),
        (f"align_demonstrations, {n} demos, dtw", [
            ("with the Python loop (baseline)", lambda: tree_with_loop("dtw")),
            ("dbnimit", lambda: align.align_demonstrations(demos, method="dtw")),
        ]),
        (f"align_demonstrations, {n} demos, ddtw", [
            ("with the Python loop (baseline)", lambda: tree_with_loop("ddtw")),
            ("dbnimit", lambda: align.align_demonstrations(demos, method="ddtw")),
        ]),
    ]

    def mock_dtw(a, b):
        Cab = align.cost_matrix(a, b)
        return align.warping_path(align.accumulated_cost_loop(Cab), Cab)

    print(f"DTW benchmark: {n} demos x {args.frames} frames, 3-D; best of {args.repeat}")
    print(f"| {'task':<50} | {'variant':<32} | {'time (ms)':>10} | {'speed-up':>8} |")
    print(f"|{'-' * 52}|{'-' * 34}|{'-' * 12}|{'-' * 10}|")
    for task, variants in groups:
        baseline = None
        for label, fn in variants:
            seconds = _best_time(fn, args.repeat)
            baseline = seconds if baseline is None else baseline
            print(f"| {task:<50} | {label:<32} | {seconds * 1e3:10.2f} | {baseline / seconds:7.1f}x |")
    aligned = align.align_demonstrations(demos, method="dtw")
    P = np.stack([d.effector.position for d in aligned])
    linear = np.stack([d.resample(d.t[0] + d.duration * np.linspace(0, 1, aligned[0].length)).effector.position
                       for d in demos])
    spread = lambda Q: float(np.linalg.norm(Q - Q.mean(0), axis=-1).max(0).mean())  # noqa: E731
    print(f"common axis: {aligned[0].length} steps; mean over time of the largest distance from the mean: "
          f"{spread(P):.4f} after DTW alignment vs {spread(linear):.4f} after linear time normalisation")
    return 0
