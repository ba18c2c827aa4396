"""``dbnimit bench ik``: the IK comparison of thesis §6.4 (figs 6.18/6.19) on Zora.

N position targets in the reachable workspace (FK of configurations drawn uniformly within the
joint limits: uniform in joint space, not in workspace volume) and N on a sphere 0.2 m outside it
(radius r_max + 0.2 around the shoulder, the intersection of the first two joint axes; r_max is the
largest shoulder distance of 20000+ sampled tips). Every method of :mod:`dbnimit.ik` starts at the
zero configuration and runs at most ``iterations`` steps with the default :class:`IKSettings`.
Reported per method: mean distance per iteration, success rate (reachable: ≤ 1 cm; unreachable:
≤ 21 cm), time per solve both as batch time / N (vectorised over targets) and as the median of
single :func:`dbnimit.ik.solve` calls.
"""

from __future__ import annotations

import argparse
import io
import time
from pathlib import Path

import numpy as np
from tqdm import tqdm

from dbnimit.fileio import atomic_write_bytes, write_json
from dbnimit.ik import METHODS, IKSettings, solve, solve_batch

NAME = "ik"
HELP = "IK study of thesis §6.4: JT, PI and DLS variants on reachable and unreachable Zora targets."

FORMAT_VERSION = 1
REACHABLE_SUCCESS_M = 0.01
UNREACHABLE_OFFSET_M = 0.2
UNREACHABLE_SUCCESS_M = 0.21
PLOT_ITERATIONS = 50
CHUNK = 2000
WORKSPACE_SAMPLES = 20000


def shoulder_point(chain) -> np.ndarray:
    """Point closest to the first two joint axes at q = 0 (their intersection for Zora), from the Jacobian.

    A revolute column (v, ω) has v = ω × (tip − p) for any point p on the axis, so tip + ω × v lies on it.
    """
    q = np.zeros(chain.n)
    J = np.asarray(chain.jacobian(q), dtype=float)
    tip = np.asarray(chain.fk(q), dtype=float)[:3, 3]
    points, dirs = [], []
    for i in range(min(2, chain.n)):
        w = J[3:, i]
        norm = np.linalg.norm(w)
        if norm < 1e-9:  # a prismatic joint: no axis point, fall back to the base
            points.append(np.zeros(3))
            dirs.append(np.zeros(3))
            continue
        w = w / norm
        points.append(tip + np.cross(w, J[:3, i] / norm))
        dirs.append(w)
    if len(points) < 2 or np.linalg.norm(np.cross(dirs[0], dirs[1])) < 1e-9:
        return points[0]
    # least-squares closest points p0 + s d0 ≈ p1 + t d1
    A = np.stack([dirs[0], -dirs[1]], axis=1)
    s, t = np.linalg.lstsq(A, points[1] - points[0], rcond=None)[0]
    return 0.5 * ((points[0] + s * dirs[0]) + (points[1] + t * dirs[1]))


def sample_configurations(chain, count: int, rng: np.random.Generator) -> np.ndarray:
    """Configurations (count, n) uniform within the joint limits (continuous joints: [−π, π))."""
    lower = np.where(np.isfinite(chain.lower), chain.lower, -np.pi)
    upper = np.where(np.isfinite(chain.upper), chain.upper, np.pi)
    return rng.uniform(lower, upper, size=(count, chain.n))


def make_targets(chain, count: int, seed: int) -> dict:
    """Reachable targets (FK of random configurations) and unreachable ones on the r_max + 0.2 m sphere."""
    rng = np.random.default_rng(seed)
    reachable = np.asarray(chain.fk(sample_configurations(chain, count, rng)))[:, :3, 3]
    cloud = np.asarray(chain.fk(sample_configurations(chain, max(WORKSPACE_SAMPLES, count), rng)))[:, :3, 3]
    shoulder = shoulder_point(chain)
    r_max = float(np.linalg.norm(np.concatenate([cloud, reachable]) - shoulder, axis=1).max())
    directions = rng.normal(size=(count, 3))
    directions /= np.linalg.norm(directions, axis=1, keepdims=True)
    unreachable = shoulder + (r_max + UNREACHABLE_OFFSET_M) * directions
    return {
        "reachable": reachable,
        "unreachable": unreachable,
        "shoulder": shoulder,
        "r_max": r_max,
    }


class UnlimitedChain:
    """A view of a chain without joint limits (every revolute joint continuous), as in the thesis's study."""

    def __init__(self, chain) -> None:
        self.chain = chain
        self.name = chain.name
        self.n = chain.n
        self.joint_types = list(chain.joint_types)
        self.lower = np.full(chain.n, -np.inf)
        self.upper = np.full(chain.n, np.inf)

    def fk(self, q: np.ndarray) -> np.ndarray:
        return self.chain.fk(q)

    def jacobian(self, q: np.ndarray) -> np.ndarray:
        return self.chain.jacobian(q)


def _solve_set(chain, targets: np.ndarray, method: str, iterations: int, settings: IKSettings, bar) -> dict:
    """Batched solves in chunks (bounded memory, progress); returns histories, returned residuals and time."""
    histories, residuals, iters = [], [], []
    seconds = 0.0
    q0 = np.zeros(chain.n)
    for start in range(0, len(targets), CHUNK):
        chunk = targets[start : start + CHUNK]
        t0 = time.perf_counter()
        res = solve_batch(chain, chunk, q0=q0, method=method, max_iter=iterations, settings=settings)
        seconds += time.perf_counter() - t0
        histories.append(res.history)
        residuals.append(res.residual)
        iters.append(res.iterations)
        bar.update(len(chunk))
    return {
        "history": np.concatenate(histories),
        "residual": np.concatenate(residuals),
        "final": np.concatenate(histories)[:, -1],
        "iterations": np.concatenate(iters),
        "seconds": seconds,
    }


def _single_solve_seconds(chain, targets: np.ndarray, method: str, iterations: int, settings: IKSettings) -> float:
    """Median wall time of one scalar :func:`solve` call over the given targets."""
    times = []
    q0 = np.zeros(chain.n)
    for target in targets:
        t0 = time.perf_counter()
        solve(chain, target, q0=q0, method=method, max_iter=iterations, settings=settings)
        times.append(time.perf_counter() - t0)
    return float(np.median(times))


def _summarise(outcome: dict, threshold: float, single_seconds: float) -> dict:
    """Per-method numbers of one target set (curves for the plots, rates and times for the table)."""
    history = outcome["history"]
    n = len(history)
    return {
        "mean_distance": history.mean(axis=0).tolist(),
        "success_curve": (history <= threshold).mean(axis=0).tolist(),
        "success_last_iterate": float((history[:, -1] <= threshold).mean()),
        "success_returned": float((outcome["residual"] <= threshold).mean()),
        "mean_final_distance": float(history[:, -1].mean()),
        "mean_returned_distance": float(outcome["residual"].mean()),
        "median_iterations": float(np.median(outcome["iterations"])),
        "seconds_per_target_batched": outcome["seconds"] / n,
        "seconds_single_solve_median": single_seconds,
    }


def plot_study(results: dict, set_name: str, title: str, threshold: float, path: Path, log_scale: bool) -> Path:
    """Two panels like thesis figs 6.18/6.19: mean distance and success rate over the first 50 iterations."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    fig = Figure(figsize=(11, 4.2))
    FigureCanvasAgg(fig)
    left, right = fig.subplots(1, 2)
    for method, per_set in results.items():
        stats = per_set[set_name]
        k = min(PLOT_ITERATIONS, len(stats["mean_distance"]) - 1)
        x = np.arange(k + 1)
        left.plot(x, stats["mean_distance"][: k + 1], label=method)
        right.plot(x, np.asarray(stats["success_curve"][: k + 1]) * 100.0, label=method)
    if log_scale:
        left.set_yscale("log")
    left.set_xlabel("iteration")
    left.set_ylabel("mean distance to target (m)")
    left.set_title(f"{title}: mean distance")
    right.set_xlabel("iteration")
    right.set_ylabel(f"success rate (%), distance ≤ {threshold * 100:.0f} cm")
    right.set_title(f"{title}: success")
    right.set_ylim(-2, 102)
    for ax in (left, right):
        ax.grid(True, alpha=0.3)
    right.legend(fontsize=8, loc="lower right")
    fig.tight_layout()
    buffer = io.BytesIO()
    fig.savefig(buffer, format="png", dpi=110)
    return atomic_write_bytes(path, buffer.getvalue())


def run_study(
    targets: int,
    out_dir: Path,
    iterations: int = 200,
    robot: str = "zora",
    seed: int = 0,
    single_solves: int = 10,
    methods: list[str] | None = None,
    progress: bool = True,
    joint_limits: bool = True,
) -> dict:
    """Run the §6.4 study with ``targets`` targets per workspace class; write two PNGs to ``out_dir``.

    Returns a JSON-ready dict: workspace facts, per method and class the mean-distance and success
    curves, success rates, iterations and seconds per solve (batched / N and single-solve median).
    """
    from dbnimit.robots import load

    chain = load(robot)
    sampling_chain = chain
    if not joint_limits:
        chain = UnlimitedChain(chain)
    out_dir = Path(out_dir)
    methods = list(METHODS) if methods is None else methods
    settings = IKSettings()
    sets = make_targets(sampling_chain, targets, seed)
    classes = {
        "reachable": (sets["reachable"], REACHABLE_SUCCESS_M),
        "unreachable": (sets["unreachable"], UNREACHABLE_SUCCESS_M),
    }
    k_single = min(single_solves, targets)
    results: dict[str, dict] = {}
    best_unreachable = np.full(targets, np.inf)
    with tqdm(total=2 * targets * len(methods), desc="ik study", unit="solve", disable=not progress) as bar:
        for method in methods:
            results[method] = {}
            for set_name, (points, threshold) in classes.items():
                bar.set_postfix_str(f"{method} / {set_name}")
                outcome = _solve_set(chain, points, method, iterations, settings, bar)
                single = _single_solve_seconds(chain, points[:k_single], method, iterations, settings)
                results[method][set_name] = _summarise(outcome, threshold, single)
                if set_name == "unreachable":
                    best_unreachable = np.minimum(best_unreachable, outcome["residual"])
    plots = [
        plot_study(results, "reachable", "reachable", REACHABLE_SUCCESS_M, out_dir / "ik_reachable.png", True),
        plot_study(results, "unreachable", "unreachable (+0.2 m)", UNREACHABLE_SUCCESS_M, out_dir / "ik_unreachable.png", False),
    ]
    return {
        "format_version": FORMAT_VERSION,
        "benchmark": NAME,
        "robot": chain.name,
        "targets": targets,
        "iterations": iterations,
        "seed": seed,
        "joint_limits": joint_limits,
        "settings": {k: v for k, v in vars(settings).items()},
        "workspace": {
            "sampling": "reachable = FK of configurations uniform within the joint limits (uniform in joint space)",
            "shoulder": sets["shoulder"].tolist(),
            "r_max": sets["r_max"],
            "unreachable_radius": sets["r_max"] + UNREACHABLE_OFFSET_M,
            # the best distance any method returned per unreachable target (ideal: 0.2 m everywhere)
            "unreachable_best_of_methods_median": float(np.median(best_unreachable)),
            "unreachable_best_of_methods_within_21cm": float((best_unreachable <= UNREACHABLE_SUCCESS_M).mean()),
        },
        "single_solves_per_class": k_single,
        "methods": results,
        "plots": [str(p) for p in plots],
    }


def format_table(study: dict) -> str:
    """The printed summary: one row per method, reachable and unreachable side by side."""
    ws = study["workspace"]
    lines = [
        f"IK study on {study['robot']}: {study['targets']} targets per class, {study['iterations']} iterations, "
        f"start q = 0; shoulder {np.round(ws['shoulder'], 3).tolist()}, r_max {ws['r_max']:.3f} m",
        f"joint limits: {'respected' if study['joint_limits'] else 'ignored (all joints continuous)'}; unreachable targets "
        f"where the best of all methods is within 21 cm: {ws['unreachable_best_of_methods_within_21cm'] * 100:.1f} %"
        f" (median best {ws['unreachable_best_of_methods_median']:.3f} m; ideal 0.2 m)",
        "",
        f"{'method':<20} | {'reach ok@last':>13} {'ok@best':>8} {'d@10 (m)':>9} {'d@50 (m)':>9} {'it.':>5} "
        f"| {'unreach ok@last':>15} {'ok@best':>8} {'d@10 (m)':>9} {'d@50 (m)':>9} "
        f"| {'ms/target batched':>17} {'ms/solve single':>15}",
    ]
    lines.append("-" * len(lines[-1]))
    for method, per_set in study["methods"].items():
        r, u = per_set["reachable"], per_set["unreachable"]
        k = min(PLOT_ITERATIONS, len(r["mean_distance"]) - 1)
        k10 = min(10, k)
        batched_ms = 1e3 * (r["seconds_per_target_batched"] + u["seconds_per_target_batched"]) / 2
        single_ms = 1e3 * (r["seconds_single_solve_median"] + u["seconds_single_solve_median"]) / 2
        lines.append(
            f"{method:<20} | {r['success_last_iterate'] * 100:12.1f}% {r['success_returned'] * 100:7.1f}% "
            f"{r['mean_distance'][k10]:9.4f} {r['mean_distance'][k]:9.4f} {r['median_iterations']:5.0f} "
            f"| {u['success_last_iterate'] * 100:14.1f}% {u['success_returned'] * 100:7.1f}% "
            f"{u['mean_distance'][k10]:9.4f} {u['mean_distance'][k]:9.4f} "
            f"| {batched_ms:17.3f} {single_ms:15.2f}"
        )
    lines.append("")
    lines.append(
        "ok@last: final iterate within threshold (1 cm / 21 cm); ok@best: the returned (best seen) configuration; "
        "d@k: mean distance after k iterations; it.: median iterations (reachable); times averaged over both classes, "
        "batched = batch wall time / N, single = median of single solve() calls."
    )
    lines.append(f"plots: {', '.join(study['plots'])}")
    return "\n".join(lines)


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--targets", type=int, default=10000, help="targets per workspace class (default: %(default)s)")
    parser.add_argument("--iterations", type=int, default=200, help="maximum iterations per solve (default: %(default)s)")
    parser.add_argument("--robot", default="zora", help="robot name or URDF path (default: %(default)s)")
    parser.add_argument("--seed", type=int, default=0, help="random seed of the targets (default: %(default)s)")
    parser.add_argument("--out", type=Path, default=Path("bench-ik"), help="folder for the PNG plots (default: %(default)s)")
    parser.add_argument("--no-limits", action="store_true", help="ignore joint limits (as the thesis's study did)")
    parser.add_argument("--json", type=Path, default=None, help="also write the full results as JSON here")


def run(args: argparse.Namespace) -> int:
    from dbnimit.errors import ConfigError

    if args.targets < 1 or args.iterations < 1:
        raise ConfigError("bench ik: --targets and --iterations must be >= 1")
    study = run_study(args.targets, args.out, iterations=args.iterations, robot=args.robot, seed=args.seed,
                      joint_limits=not args.no_limits)
    print(format_table(study))
    if args.json is not None:
        write_json(args.json, study)
        print(f"json: {args.json}")
    return 0
