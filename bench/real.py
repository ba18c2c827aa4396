"""``dbnimit bench real``: leave-one-out accuracy on real human demonstrations (pbdlib data).

Protocol of the data folder's README.md: reach_target — learn from 8 of the 9 demos, reproduce
the 9th given its start point and its two frames ("start", "target"); letters — within each
letter over its first 10 demos, reproduce the held-out one given its start and end points
(constant frames "start", "end", world frame). Reproduction and held-out demo are resampled to
100 points by normalised time; RMSE = sqrt(mean_t ‖x̂(t) − x(t)‖²), endpoint error ‖x̂(end) − x(end)‖.
Reproduction is point-mode fusion (:func:`dbnimit.fusion.fuse`). Results: docs/benchmarks.md.
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path

import numpy as np

from ..demonstration import Demonstration, Trajectory
from ..errors import ConfigError
from ..fileio import write_json
from ..fusion import fuse
from ..learning import learn
from ..scene import Scene
from ..task import Task

NAME = "real"
HELP = "Leave-one-out RMSE on the pbdlib human demonstrations (reach_target or letters)."

EVAL_POINTS = 100
LETTER_DEMOS = 10
DEFAULT_BANDWIDTH = {"reach": 0.05, "letters": 0.01}


def reach_task(bandwidth: float = 0.05, alignment: str = "none") -> Task:
    """The reach_target task: the effector's own start and the target frame (local frame)."""
    return Task.from_dict(
        {
            "name": "reach_target",
            "robot": "point",
            "dim": 2,
            "objects": ["start", "target"],
            "relations": [
                {"object": "effector", "reference": "initial"},
                {"object": "target", "reference": "initial", "frame": "object"},
            ],
            "alignment": {"method": alignment},
            "kernel": {"bandwidth": bandwidth, "variance_floor": {"position": 1e-4}},
        },
        source="bench/real.py (reach_target)",
    )


def letters_task(bandwidth: float = 0.05, alignment: str = "none") -> Task:
    """The letters task: constant start and end points, world-frame relations."""
    return Task.from_dict(
        {
            "name": "letters",
            "robot": "point",
            "dim": 2,
            "objects": ["start", "end"],
            "relations": [
                {"object": "start", "reference": "initial"},
                {"object": "end", "reference": "initial"},
            ],
            "alignment": {"method": alignment},
            "kernel": {"bandwidth": bandwidth, "variance_floor": {"position": 1e-4}},
        },
        source="bench/real.py (letters)",
    )


def resample_normalised(x: np.ndarray, n: int = EVAL_POINTS) -> np.ndarray:
    """A trajectory (T, d) resampled linearly to n points by normalised time."""
    x = np.asarray(x, dtype=float)
    s, q = np.linspace(0.0, 1.0, len(x)), np.linspace(0.0, 1.0, n)
    return np.stack([np.interp(q, s, x[:, k]) for k in range(x.shape[1])], axis=1)


def trajectory_errors(reproduced: np.ndarray, demo: np.ndarray) -> tuple[float, float]:
    """RMSE and endpoint error between two trajectories after resampling both to 100 points."""
    a, b = resample_normalised(reproduced), resample_normalised(demo)
    return float(np.sqrt(np.mean(np.sum((a - b) ** 2, axis=1)))), float(np.linalg.norm(a[-1] - b[-1]))


def _scene_of(demo: Demonstration) -> Scene:
    objects = {}
    for name, tr in demo.objects.items():
        pose = {"position": tr.position[0]}
        if tr.orientation is not None:
            pose["orientation"] = tr.orientation[0]
        objects[name] = pose
    return Scene(objects=objects, start_effector=demo.effector.position[0])


def leave_one_out(task: Task, demos: list[Demonstration], regression: str = "nw") -> list[dict]:
    """Per held-out demo: name, RMSE and endpoint error of the fused reproduction learned from the others."""
    rows = []
    for i, held_out in enumerate(demos):
        skill = learn(task, [d for j, d in enumerate(demos) if j != i], regression=regression)
        fused = fuse(skill, _scene_of(held_out))
        rmse, endpoint = trajectory_errors(fused.mean, held_out.effector.position)
        rows.append({"name": held_out.name, "rmse": rmse, "endpoint": endpoint})
    return rows


def with_endpoint_frames(demo: Demonstration) -> Demonstration:
    """A letter demo with constant objects "start" and "end" at its first and last points."""
    x = demo.effector.position
    return Demonstration(demo.t, effector=Trajectory(x), objects={"start": Trajectory(x[0]), "end": Trajectory(x[-1])},
                         name=demo.name, metadata=dict(demo.metadata))


def run_reach(folder: Path, bandwidth: float, alignment: str, regression: str) -> dict:
    """Leave-one-out over the 9 reach_target demos."""
    from ..pbdlib import load_reach_target

    demos = load_reach_target(folder / "reach_target" if (folder / "reach_target").is_dir() else folder)
    rows = leave_one_out(reach_task(bandwidth, alignment), demos, regression)
    return {"per_demo": rows, "per_demo_kind": "held-out demo"}


def run_letters(folder: Path, bandwidth: float, alignment: str, regression: str) -> dict:
    """Leave-one-out within each letter over its first 10 demos; one row per letter (mean over its folds)."""
    from ..pbdlib import load_letters

    letters_dir = folder / "letters" if (folder / "letters").is_dir() else folder
    rows = []
    for file in sorted(letters_dir.glob("*.npz")):
        demos = [with_endpoint_frames(d) for d in load_letters(file)[:LETTER_DEMOS]]
        folds = leave_one_out(letters_task(bandwidth, alignment), demos, regression)
        rows.append({
            "name": file.stem,
            "rmse": float(np.mean([f["rmse"] for f in folds])),
            "endpoint": float(np.mean([f["endpoint"] for f in folds])),
        })
    return {"per_demo": rows, "per_demo_kind": "letter (mean over its 10 leave-one-out folds)"}


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--data", type=Path, default=None,
                        help="pbdlib data folder (default: the shared folder, see dbnimit.pbdlib)")
    parser.add_argument("--kind", choices=("reach", "letters"), default="reach", help="data set (default: %(default)s)")
    parser.add_argument("--bandwidth", type=float, default=None,
                        help="kernel bandwidth in normalised time (default: 0.05 for reach, 0.01 for letters)")
    parser.add_argument("--alignment", choices=("none", "dtw", "ddtw"), default="none",
                        help="align the training demos first (default: %(default)s)")
    parser.add_argument("--regression", choices=("nw", "gp"), default="nw",
                        help="Nadaraya-Watson or Gaussian process (default: %(default)s)")
    parser.add_argument("--json", type=Path, default=None, help="write the results as JSON here")


def run(args: argparse.Namespace) -> int:
    from ..pbdlib import default_data_folder

    folder = args.data if args.data is not None else default_data_folder()
    if folder is None or not Path(folder).is_dir():
        raise ConfigError(f"--data: expected the pbdlib data folder, got {folder}")
    bandwidth = args.bandwidth if args.bandwidth is not None else DEFAULT_BANDWIDTH[args.kind]
    if not bandwidth > 0:
        raise ConfigError(f"--bandwidth: expected a number > 0, got {bandwidth}")
    args.bandwidth = bandwidth
    started = time.perf_counter()
    runner = run_reach if args.kind == "reach" else run_letters
    result = runner(Path(folder), args.bandwidth, args.alignment, args.regression)
    seconds = time.perf_counter() - started
    rows = result["per_demo"]
    out = {
        "kind": args.kind,
        "bandwidth": args.bandwidth,
        "alignment": args.alignment,
        "regression": args.regression,
        "rmse_mean": float(np.mean([r["rmse"] for r in rows])),
        "endpoint_mean": float(np.mean([r["endpoint"] for r in rows])),
        "seconds": seconds,
        **result,
    }
    print(f"{'name':<10} {'rmse':>8} {'endpoint':>9}   ({result['per_demo_kind']})")
    for r in rows:
        print(f"{r['name']:<10} {r['rmse']:8.3f} {r['endpoint']:9.3f}")
    print(f"{'mean':<10} {out['rmse_mean']:8.3f} {out['endpoint_mean']:9.3f}")
    print(f"{args.kind}: h={args.bandwidth}, alignment={args.alignment}, regression={args.regression}, {seconds:.2f} s")
    if args.json is not None:
        write_json(args.json, out)
    return 0
