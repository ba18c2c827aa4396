"""``dbnimit bench real``: leave-one-out accuracy on real human demonstrations (pbdlib data).

Protocol of the data folder's README.md: reach_target — learn from 8 of the 9 demos, reproduce
the 9th given its start point and its two frames ("start", "target"); letters — within each
letter over its first 10 demos, reproduce the held-out one given its start and end points
(constant frames "start", "end", world frame). Reproduction and held-out demo are resampled to
100 points by normalised time; RMSE = sqrt(mean_t ‖x̂(t) − x(t)‖²), endpoint error ‖x̂(end) − x(end)‖.

The tasks are the shipped ``tasks/reach_target.yaml`` and ``tasks/letters.yaml``; command-line
options override their kernel settings. Reproduction is point-mode fusion
(:func:`dbnimit.fusion.fuse`) or the factor-graph MAP (``dbnimit.reproduce(..., method="batch")``,
smoothness prior σ_v from the training demos, :func:`velocity_sigma_of`). ``--method conditioned`` / ``trajectory``
use the trajectory-level model (:mod:`dbnimit.learning.trajectory`): its conditioned mean, or the batch
MAP with its factor ``trajectory_prior`` in place of the smoothness prior. ``--bandwidth cv`` /
``--shrinkage cv`` / ``--ridge cv`` choose h / the correlation shrinkage / the model's λ per fold by an
inner leave-one-out over that fold's training demos only. ``--mix cv`` (the default) mixes each fold's path
with the blended mean, ``w · path + (1 − w) · blended``, by the weight ``w`` an inner leave-one-out over the
fold's training demos picks (:mod:`dbnimit.learning.baseline_mix`): the default never needs to lose to that
baseline. Every row also reports the baseline "mean of the demonstrations blended to start/end"
(:func:`blended_mean`) on the same fold. Results: docs/benchmarks.md.
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path
from typing import Sequence

import numpy as np

from ..demonstration import Demonstration, Trajectory
from ..errors import ConfigError
from ..fileio import write_json
from ..fusion import fuse
from ..learning import Skill, learn
from ..scene import Scene
from ..task import COVARIANCES, REGRESSIONS, Task

NAME = "real"
HELP = "Leave-one-out RMSE on the pbdlib human demonstrations (reach_target or letters)."

EVAL_POINTS = 100
LETTER_DEMOS = 10
TASK_FILES = {"reach": "reach_target", "letters": "letters"}
METHODS = ("fusion", "batch", "trajectory", "conditioned")
"""fusion / batch: the per-slice model; trajectory: batch MAP with the trajectory model's factor added;
conditioned: the trajectory model's conditioned mean itself (no solve)."""
TRAJECTORY_METHODS = ("trajectory", "conditioned")
RIDGE_GRID = (0.3, 1.0, 3.0, 10.0, 100.0, float("inf"))
"""Candidate λ of ``--ridge cv`` (the trajectory model's feature regression)."""
BANDWIDTH_GRID = {"reach": (0.02, 0.03, 0.05, 0.08), "letters": (0.005, 0.01, 0.02, 0.05)}
"""Candidate bandwidths of ``--bandwidth cv`` (normalised time)."""
SHRINKAGE_GRID = (0.0, 0.1, 0.2, 0.4)
"""Candidate correlation shrinkages of ``--shrinkage cv``."""
CHAIN_GRID = tuple((rank, white) for rank in (1, 2, 4, 8) for white in (0.05, 0.2, 1.0))
"""Candidate (rank, white fraction) of the trajectory model of ``--chain cv`` (method trajectory: they shape the
Gauss–Markov chain of the factor, not the conditioned mean)."""


def shipped_task(kind: str, **kernel: object) -> Task:
    """The shipped task of ``kind`` ("reach" | "letters") with some ``kernel`` keys replaced."""
    from .. import tasks

    source = tasks.path(TASK_FILES[kind])
    base = Task.load(source)
    d = base.to_dict()
    d["kernel"].update({k: v for k, v in kernel.items() if v is not None})
    return Task.from_dict(d, source=str(source))


def with_kernel(task: Task, bandwidth: float | None = None, shrinkage: float | None = None) -> Task:
    """The same task with another kernel bandwidth and/or correlation shrinkage (None: unchanged)."""
    d = task.to_dict()
    if bandwidth is not None:
        d["kernel"]["bandwidth"] = float(bandwidth)
    if shrinkage is not None:
        d["kernel"]["shrinkage"] = float(shrinkage)
    return Task.from_dict(d, source=task.source)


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
    """What the protocol gives of a held-out demo: its objects' initial poses and the effector's start."""
    from dbnimit.learning.trajectory import demonstration_scene

    return demonstration_scene(demo)


def velocity_sigma_of(demos: Sequence[Demonstration]) -> float:
    """σ_v of the batch smoothness prior: RMS per-axis effector velocity of the (training) demos, units/s.

    The prior q_{t+1} − q_t ~ N(0, (σ_v Δt)²) then says "as fast as the demonstrators typically
    move", fixed a priori from the training data (never from the held-out demo).
    """
    v = np.concatenate([np.diff(d.effector.position, axis=0) / np.diff(d.t)[:, None] for d in demos])
    return float(np.sqrt(np.mean(v * v)))


def reproduce_trajectory(skill: Skill, scene: Scene, method: str, velocity_sigma: float | None = None) -> np.ndarray:
    """The reproduced effector trajectory (L, dim): fused mean, the batch MAP with smoothness σ_v (with the
    trajectory model's factor for "trajectory"), or the trajectory model's conditioned mean ("conditioned")."""
    if method == "fusion":
        return fuse(skill, scene).mean
    if method == "conditioned":
        from ..learning.trajectory import scene_frames

        frames = scene_frames(skill.relations, scene, skill.seconds, skill.duration)
        return skill.trajectory.condition(*frames)[0]   # conditioning on the start too: reach 4.88 -> 5.48
    from ..reproduction import reproduce

    settings = None if velocity_sigma is None else {"velocity_sigma": float(velocity_sigma)}
    if method == "trajectory":
        from ..inference.adapter import trajectory_settings

        settings = trajectory_settings(skill, settings)
    return np.asarray(reproduce(skill, scene, method="batch", settings=settings).effector)


def blended_mean(task: Task, train: list[Demonstration], held_out: Demonstration, steps: int = EVAL_POINTS) -> np.ndarray:
    """The baseline: the training demos' mean path (by normalised time) shifted by a linear blend so that it
    starts at the held-out demo's start and ends where the task's last relation puts the end.

    m(s) + (1 − s)(x_0 − m(0)) + s(ê − m(1)); ê = p + R μ̄ with (p, R) the held-out scene's pose of the last
    relation's object and μ̄ the training demos' mean final offset in that frame (letters: the end point).
    """
    from ..learning.relations import rotation_matrices

    rel = task.relations[-1]
    m = np.mean([resample_normalised(d.effector.position, steps) for d in train], axis=0)

    def frame(d: Demonstration) -> tuple[np.ndarray, np.ndarray]:
        ref = _scene_of(d).reference_pose(rel, np.array([0.0]), 1.0)
        R = rotation_matrices(ref)[0] if rel.frame == "object" else np.eye(task.dim)
        return np.asarray(ref.position, dtype=float)[0], np.asarray(R, dtype=float)

    offsets = []
    for d in train:
        p, R = frame(d)
        offsets.append(R.T @ (d.effector.position[-1] - p))
    p, R = frame(held_out)
    end = p + R @ np.mean(offsets, axis=0)
    s = np.linspace(0.0, 1.0, steps)[:, None]
    return m + (1.0 - s) * (held_out.effector.position[0] - m[0]) + s * (end - m[-1])


def select_ridge(task: Task, train: list[Demonstration], regression: str | None = None,
                 grid: Sequence[float] = RIDGE_GRID, method: str = "conditioned") -> tuple[float, dict[float, float]]:
    """The λ of ``grid`` with the lowest inner leave-one-out RMSE of ``method`` over ``train`` only: the conditioned
    mean (one fit per inner fold serves every λ), or the ``trajectory`` MAP itself (a solve per λ and inner fold: the
    conditioned mean prefers a larger λ than the MAP does, docs/benchmarks.md)."""
    from ..learning.trajectory import fit_trajectory, scene_frames

    scores = {float(r): [] for r in grid}
    for i, held in enumerate(train):
        inner = [d for j, d in enumerate(train) if j != i]
        if method == "trajectory":
            for r in scores:
                scores[r].append(fold_errors(task, inner, held, regression, "trajectory", r)[0])
            continue
        skill = learn(task, inner, regression=regression)
        frames = scene_frames(skill.relations, _scene_of(held), skill.seconds, skill.duration)
        for model in fit_trajectory(skill, inner, ridge=list(grid)):
            scores[model.ridge].append(trajectory_errors(model.condition(*frames)[0], held.effector.position)[0])
    means = {r: float(np.mean(v)) for r, v in scores.items()}
    return min(means, key=means.get), means


def fold_errors(task: Task, train: list[Demonstration], held_out: Demonstration, regression: str | None,
                method: str, ridge: float | None = None, chain: tuple[int, float] | None = None) -> tuple[float, float]:
    """RMSE and endpoint error of the reproduction of ``held_out`` learned from ``train`` (``chain``: the trajectory
    model's (rank, white fraction), default the model's)."""
    return trajectory_errors(fold_path(task, train, held_out, regression, method, ridge, chain), held_out.effector.position)


def fold_path(task: Task, train: list[Demonstration], held_out: Demonstration, regression: str | None,
              method: str, ridge: float | None = None, chain: tuple[int, float] | None = None) -> np.ndarray:
    """The reproduction (L, dim) of ``held_out``'s scene learned from ``train`` (as :func:`fold_errors`)."""
    trajectory: bool | dict = False
    if method in TRAJECTORY_METHODS:
        trajectory = {} if ridge is None else {"ridge": ridge}
        if chain is not None:
            trajectory.update(rank=int(chain[0]), white=float(chain[1]))
        trajectory = trajectory or True
    skill = learn(task, train, regression=regression, trajectory=trajectory)
    sigma = velocity_sigma_of(train) if method in ("batch", "trajectory") else None
    return reproduce_trajectory(skill, _scene_of(held_out), method, sigma)


def select_mix(task: Task, train: list[Demonstration], regression: str | None, method: str,
                     ridge: float | None = None, chain: tuple[int, float] | None = None) -> tuple[float, dict]:
    """The weight of the method's path against the blended mean (:func:`dbnimit.learning.baseline_mix.choose_mix`)
    by an inner leave-one-out over ``train`` only; and every weight's score."""
    from ..learning.baseline_mix import choose_mix

    models, baselines, held = [], [], []
    for i, d in enumerate(train):
        inner = [e for j, e in enumerate(train) if j != i]
        models.append(fold_path(task, inner, d, regression, method, ridge, chain))
        baselines.append(blended_mean(task, inner, d))
        held.append(d.effector.position)
    return choose_mix(models, baselines, held)


def select_chain(task: Task, train: list[Demonstration], regression: str | None = None, ridge: float | None = None,
                 grid: Sequence[tuple[int, float]] = CHAIN_GRID) -> tuple[tuple[int, float], dict]:
    """The (rank, white) of ``grid`` with the lowest inner leave-one-out RMSE of the ``trajectory`` method over
    ``train`` only (the held-out demo of the outer fold is never looked at); and every candidate's score."""
    scores = {}
    for chain in grid:
        rmse = [fold_errors(task, [d for j, d in enumerate(train) if j != i], held, regression, "trajectory", ridge,
                            chain)[0] for i, held in enumerate(train)]
        scores[(int(chain[0]), float(chain[1]))] = float(np.mean(rmse))
    return min(scores, key=scores.get), scores


def select_kernel(task: Task, demos: list[Demonstration], bandwidths: Sequence[float] | None = None,
                  shrinkages: Sequence[float] | None = None, regression: str | None = None,
                  method: str = "fusion") -> tuple[Task, dict[tuple[float, float], float]]:
    """The task with the (bandwidth, shrinkage) of the grids that has the lowest mean inner leave-one-out
    RMSE over ``demos`` (a None grid keeps the task's value; ties: the first); and every candidate's score."""
    hs = tuple(bandwidths) if bandwidths is not None else (task.kernel.bandwidth,)
    lams = tuple(shrinkages) if shrinkages is not None else (task.kernel.shrinkage,)
    scores = {}
    for h in hs:
        for lam in lams:
            candidate = with_kernel(task, h, lam)
            rmse = [fold_errors(candidate, [d for j, d in enumerate(demos) if j != i], demo, regression, method)[0]
                    for i, demo in enumerate(demos)]
            scores[(float(h), float(lam))] = float(np.mean(rmse))
    h, lam = min(scores, key=scores.get)
    return with_kernel(task, h, lam), scores


def fold_row(task: Task, demos: list[Demonstration], i: int, regression: str | None = None, method: str = "fusion",
             bandwidth_grid: Sequence[float] | None = None, shrinkage_grid: Sequence[float] | None = None,
             ridge: float | str | None = None, chain: str | None = None, mix: str | None = None) -> dict:
    """The row of fold ``i`` of :func:`leave_one_out`: demo ``i`` held out, reproduced from the others (``mix="cv"``:
    mixed with the blended mean by the weight :func:`select_mix` picks on the others alone)."""
    held_out = demos[i]
    train = [d for j, d in enumerate(demos) if j != i]
    fold_task = task
    if bandwidth_grid is not None or shrinkage_grid is not None:
        fold_task, _ = select_kernel(task, train, bandwidth_grid, shrinkage_grid, regression, method)
    fold_ridge = ridge
    if method in TRAJECTORY_METHODS and ridge == "cv":
        fold_ridge, _ = select_ridge(fold_task, train, regression, method=method)
    fold_chain = None
    if method == "trajectory" and chain == "cv":
        fold_chain, _ = select_chain(fold_task, train, regression, None if fold_ridge is None else float(fold_ridge))
    lam = None if fold_ridge is None else float(fold_ridge)
    path = fold_path(fold_task, train, held_out, regression, method, lam, fold_chain)
    baseline = blended_mean(task, train, held_out)
    weight = None
    if mix == "cv":
        from ..learning.baseline_mix import mixed_path

        weight, _ = select_mix(fold_task, train, regression, method, lam, fold_chain)
        path = mixed_path(path, baseline, weight)
    rmse, endpoint = trajectory_errors(path, held_out.effector.position)
    base_rmse, base_endpoint = trajectory_errors(baseline, held_out.effector.position)
    used_ridge = None
    if method in TRAJECTORY_METHODS:
        from ..learning.trajectory import DEFAULT_RIDGE

        used_ridge = DEFAULT_RIDGE if fold_ridge is None else float(fold_ridge)
    return {"name": held_out.name, "rmse": rmse, "endpoint": endpoint,
            "baseline_rmse": base_rmse, "baseline_endpoint": base_endpoint,
            "bandwidth": fold_task.kernel.bandwidth, "shrinkage": fold_task.kernel.shrinkage,
            "ridge": used_ridge, "chain": None if fold_chain is None else list(fold_chain), "mix": weight}


def _fold_item(item, shared: dict) -> dict:
    """Sweep item (:mod:`dbnimit.sweep`): fold ``item.params["fold"]`` of group ``item.params["group"]``."""
    p = item.params
    return fold_row(shared["task"], shared["groups"][p["group"]], p["fold"], **shared["options"])


def leave_one_out_groups(task: Task, groups: dict[str, list[Demonstration]], regression: str | None = None,
                         method: str = "fusion", bandwidth_grid: Sequence[float] | None = None,
                         shrinkage_grid: Sequence[float] | None = None, ridge: float | str | None = None,
                         chain: str | None = None, parallel: dict | None = None,
                         mix: str | None = None) -> dict[str, list[dict]]:
    """:func:`leave_one_out` within each group of demos, every fold of every group one sweep item run by
    :func:`dbnimit.sweep.run_items` (``parallel``: its ``workers`` / ``ray`` / ``progress``; default: this process)."""
    from ..sweep import make_items, run_items

    params = [{"group": g, "fold": i} for g, demos in groups.items() for i in range(len(demos))]
    shared = {"task": task, "groups": groups,
              "options": {"regression": regression, "method": method, "bandwidth_grid": bandwidth_grid,
                          "shrinkage_grid": shrinkage_grid, "ridge": ridge, "chain": chain, "mix": mix}}
    kwargs = {"workers": 1, "progress": False, "desc": "folds", **(parallel or {})}
    records = run_items(_fold_item, make_items(params), shared, **kwargs)
    out: dict[str, list[dict]] = {g: [] for g in groups}
    for p, r in zip(params, records):
        out[p["group"]].append({k: v for k, v in r.items() if k != "seconds"})
    return out


def leave_one_out(task: Task, demos: list[Demonstration], regression: str | None = None, method: str = "fusion",
                  bandwidth_grid: Sequence[float] | None = None,
                  shrinkage_grid: Sequence[float] | None = None, ridge: float | str | None = None,
                  chain: str | None = None, parallel: dict | None = None, mix: str | None = None) -> list[dict]:
    """Per held-out demo: name, RMSE, endpoint error, the blended-mean baseline's RMSE and endpoint error on the
    same fold, and the bandwidth/shrinkage/ridge/chain used, reproduced from the others (:func:`fold_row`).

    With a grid (or ``ridge="cv"``, ``chain="cv"``), that setting of each fold is chosen by :func:`select_kernel` /
    :func:`select_ridge` / :func:`select_chain` on the fold's training demos only (the held-out demo is never
    looked at).
    """
    return leave_one_out_groups(task, {"": list(demos)}, regression, method, bandwidth_grid, shrinkage_grid, ridge,
                                chain, parallel, mix)[""]


def with_endpoint_frames(demo: Demonstration) -> Demonstration:
    """A letter demo with constant objects "start" and "end" at its first and last points."""
    x = demo.effector.position
    return Demonstration(demo.t, effector=Trajectory(x), objects={"start": Trajectory(x[0]), "end": Trajectory(x[-1])},
                         name=demo.name, metadata=dict(demo.metadata))


def run_reach(folder: Path, task: Task, regression: str | None, method: str,
              bandwidth_grid: Sequence[float] | None = None, shrinkage_grid: Sequence[float] | None = None,
              ridge: float | str | None = None, chain: str | None = None, parallel: dict | None = None,
              mix: str | None = None) -> dict:
    """Leave-one-out over the 9 reach_target demos."""
    from ..pbdlib import load_reach_target

    demos = load_reach_target(folder / "reach_target" if (folder / "reach_target").is_dir() else folder)
    rows = leave_one_out(task, demos, regression, method, bandwidth_grid, shrinkage_grid, ridge, chain, parallel, mix)
    return {"per_demo": rows, "per_demo_kind": "held-out demo"}


def run_letters(folder: Path, task: Task, regression: str | None, method: str,
                bandwidth_grid: Sequence[float] | None = None, shrinkage_grid: Sequence[float] | None = None,
                ridge: float | str | None = None, chain: str | None = None, parallel: dict | None = None,
                letter_demos: str = "first", mix: str | None = None) -> dict:
    """Leave-one-out within each letter over its first 10 demos (the protocol); one row per letter (mean over its
    folds). ``letter_demos="last"``: over its last 10 instead, for the letters that have more than 10 (a check on
    other folds than the defaults were chosen on)."""
    from ..pbdlib import load_letters

    if letter_demos not in ("first", "last"):
        raise ConfigError(f"--letter-demos: expected 'first' or 'last', got {letter_demos!r}")
    letters_dir = folder / "letters" if (folder / "letters").is_dir() else folder
    groups = {}
    for file in sorted(letters_dir.glob("*.npz")):
        demos = load_letters(file)
        if letter_demos == "last" and len(demos) <= LETTER_DEMOS:
            continue
        chosen = demos[:LETTER_DEMOS] if letter_demos == "first" else demos[-LETTER_DEMOS:]
        groups[file.stem] = [with_endpoint_frames(d) for d in chosen]
    if not groups:
        raise ConfigError(f"--data: no letter in {letters_dir} has more than {LETTER_DEMOS} demos (--letter-demos last)")
    per_letter = leave_one_out_groups(task, groups, regression, method, bandwidth_grid, shrinkage_grid, ridge, chain,
                                      parallel, mix)
    rows = []
    for name, folds in per_letter.items():
        ridges = [f["ridge"] for f in folds if f["ridge"] is not None]
        rows.append({
            "name": name,
            "rmse": float(np.mean([f["rmse"] for f in folds])),
            "endpoint": float(np.mean([f["endpoint"] for f in folds])),
            "baseline_rmse": float(np.mean([f["baseline_rmse"] for f in folds])),
            "baseline_endpoint": float(np.mean([f["baseline_endpoint"] for f in folds])),
            "ridge": float(np.median(ridges)) if ridges else None,
            "mix": float(np.median([f["mix"] for f in folds])) if folds[0]["mix"] is not None else None,
            "bandwidth": float(np.median([f["bandwidth"] for f in folds])),
            "shrinkage": float(np.median([f["shrinkage"] for f in folds])),
        })
    return {"per_demo": rows, "per_demo_kind": "letter (mean over its 10 leave-one-out folds)"}


def _number_or_cv(value: str) -> float | str:
    if value == "cv":
        return value
    try:
        return float(value)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a number or 'cv', got {value!r}") from None


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--data", type=Path, default=None,
                        help="pbdlib data folder (default: the one `dbnimit data fetch pbdlib` filled)")
    parser.add_argument("--kind", choices=("reach", "letters"), default="reach", help="data set (default: %(default)s)")
    parser.add_argument("--method", choices=METHODS, default="trajectory",
                        help="reproduction: product/GLS fusion, the factor-graph batch MAP with the smoothness prior or with "
                             "the trajectory model's factor, or that model's conditioned mean (default: %(default)s, the "
                             "same on both data sets)")
    parser.add_argument("--bandwidth", type=_number_or_cv, default=None,
                        help="kernel bandwidth in normalised time, or 'cv' (inner leave-one-out over "
                             f"{BANDWIDTH_GRID['reach']} / {BANDWIDTH_GRID['letters']}); default: the task file's")
    parser.add_argument("--alignment", choices=("none", "dtw", "ddtw"), default=None,
                        help="align the training demos first (default: the task file's, none)")
    parser.add_argument("--regression", choices=REGRESSIONS, default=None,
                        help="Nadaraya-Watson, local-linear or Gaussian process (default: the task file's)")
    parser.add_argument("--covariance", choices=COVARIANCES, default=None,
                        help="relations independent or with their joint covariance (default: the task file's)")
    parser.add_argument("--shrinkage", type=_number_or_cv, default=None,
                        help="shrinkage of the relations' correlations towards 0, in [0, 1], or 'cv' (inner "
                             f"leave-one-out over {SHRINKAGE_GRID}); default: the task file's")
    parser.add_argument("--ridge", type=_number_or_cv, default=None,
                        help="λ of the trajectory model's feature regression (methods trajectory/conditioned), or 'cv' "
                             f"(inner leave-one-out over {RIDGE_GRID}); default: the model's")
    parser.add_argument("--chain", choices=("cv",), default=None,
                        help="method trajectory: choose the model's (rank, white fraction) per fold by an inner "
                             f"leave-one-out over {len(CHAIN_GRID)} candidates (default: the model's)")
    parser.add_argument("--mix", choices=("cv", "off"), default="cv",
                        help="mix each fold's path with the blended mean by the weight an inner leave-one-out over its "
                             "training demos picks (1 = the method, 0 = the blended mean; dbnimit.learning.baseline_mix), or "
                             "not (default: %(default)s)")
    parser.add_argument("--letter-demos", choices=("first", "last"), default="first",
                        help="letters: the folds run over each letter's first 10 demos (the protocol, default) or its "
                             "last 10 (letters with more than 10 only: other folds than the defaults were chosen on)")
    parser.add_argument("--json", type=Path, default=None, help="write the results as JSON here")
    from ..sweep import add_parallel_arguments

    add_parallel_arguments(parser)


def _task_from_args(args: argparse.Namespace) -> Task:
    bandwidth = args.bandwidth if isinstance(args.bandwidth, float) else None
    if bandwidth is not None and not bandwidth > 0:
        raise ConfigError(f"--bandwidth: expected a number > 0 or 'cv', got {bandwidth}")
    shrinkage = args.shrinkage if isinstance(args.shrinkage, float) else None
    if shrinkage is not None and not 0.0 <= shrinkage <= 1.0:
        raise ConfigError(f"--shrinkage: expected a fraction in [0, 1] or 'cv', got {shrinkage}")
    task = shipped_task(args.kind, bandwidth=bandwidth, regression=args.regression, covariance=args.covariance,
                        shrinkage=shrinkage)
    if args.alignment is not None:
        d = task.to_dict()
        d["alignment"]["method"] = args.alignment
        task = Task.from_dict(d, source=task.source)
    return task


def run(args: argparse.Namespace) -> int:
    from ..pbdlib import default_data_folder

    folder = args.data if args.data is not None else default_data_folder()
    if folder is None or not Path(folder).is_dir():
        raise ConfigError(f"--data: expected the pbdlib data folder, got {folder} (run: dbnimit data fetch pbdlib)")
    task = _task_from_args(args)
    grid = BANDWIDTH_GRID[args.kind] if args.bandwidth == "cv" else None
    shrink_grid = SHRINKAGE_GRID if args.shrinkage == "cv" else None
    if shrink_grid is not None and task.kernel.covariance != "joint":
        raise ConfigError("--shrinkage cv: expected --covariance joint (shrinkage acts on the joint covariance only)")
    started = time.perf_counter()
    runner = run_reach if args.kind == "reach" else run_letters
    if args.ridge is not None and args.method not in TRAJECTORY_METHODS:
        raise ConfigError(f"--ridge: expected --method trajectory or conditioned, got {args.method}")
    if isinstance(args.ridge, float) and not args.ridge >= 0:
        raise ConfigError(f"--ridge: expected a number >= 0 or 'cv', got {args.ridge}")
    if args.chain is not None and args.method != "trajectory":
        raise ConfigError(f"--chain: expected --method trajectory, got {args.method}")
    from ..sweep import engine_name, parallel_kwargs

    if args.kind == "reach" and args.letter_demos != "first":
        raise ConfigError("--letter-demos: expected --kind letters")
    extra = {"letter_demos": args.letter_demos} if args.kind == "letters" else {}
    extra["mix"] = None if args.mix == "off" else args.mix
    result = runner(Path(folder), task, None, args.method, grid, shrink_grid, args.ridge, args.chain,
                    {**parallel_kwargs(args), "progress": True}, **extra)
    seconds = time.perf_counter() - started
    rows = result["per_demo"]
    kernel = task.kernel
    out = {
        "kind": args.kind,
        "method": args.method,
        "bandwidth": "cv" if grid is not None else kernel.bandwidth,
        "bandwidth_grid": list(grid) if grid is not None else None,
        "alignment": task.alignment.method,
        "regression": kernel.regression,
        "covariance": kernel.covariance,
        "shrinkage": "cv" if shrink_grid is not None else kernel.shrinkage,
        "shrinkage_grid": list(shrink_grid) if shrink_grid is not None else None,
        "relations": [r.key for r in task.relations],
        "ridge": args.ridge if args.method in TRAJECTORY_METHODS else None,
        "chain": args.chain,
        "mix": args.mix,
        "letter_demos": args.letter_demos if args.kind == "letters" else None,
        "rmse_mean": float(np.mean([r["rmse"] for r in rows])),
        "endpoint_mean": float(np.mean([r["endpoint"] for r in rows])),
        "baseline_rmse_mean": float(np.mean([r["baseline_rmse"] for r in rows])),
        "baseline_endpoint_mean": float(np.mean([r["baseline_endpoint"] for r in rows])),
        "seconds": seconds,
        "engine": engine_name(args.workers, args.ray),
        **result,
    }
    print(f"{'name':<10} {'rmse':>8} {'endpoint':>9} {'baseline':>9} {'b.endp':>7} {'h':>7} {'shrink':>7} {'ridge':>7} "
          f"{'mix':>5}"
          f"   ({result['per_demo_kind']}; baseline = mean of the demos blended to start/end, same folds)")
    for r in rows:
        ridge = "-" if r.get("ridge") is None else f"{r['ridge']:.0f}"
        w = "-" if r.get("mix") is None else f"{r['mix']:.2f}"
        print(f"{r['name']:<10} {r['rmse']:8.3f} {r['endpoint']:9.3f} {r['baseline_rmse']:9.3f} "
              f"{r['baseline_endpoint']:7.3f} {r['bandwidth']:7.3f} {r['shrinkage']:7.2f} {ridge:>7} {w:>5}")
    print(f"{'mean':<10} {out['rmse_mean']:8.3f} {out['endpoint_mean']:9.3f} {out['baseline_rmse_mean']:9.3f} "
          f"{out['baseline_endpoint_mean']:7.3f}")
    print(f"{args.kind}: method={args.method}, h={out['bandwidth']}, alignment={out['alignment']}, "
          f"regression={kernel.regression}, covariance={kernel.covariance} (shrinkage {out['shrinkage']}), "
          f"relations={', '.join(out['relations'])}, {seconds:.2f} s on {out['engine']}")
    if args.json is not None:
        write_json(args.json, out)
    return 0
