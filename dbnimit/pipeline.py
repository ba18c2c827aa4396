"""The whole chain of imitation (thesis §5.1, data acquisition ch. 4) as functions, one per stage, each timed:

demonstrate → render → perceive → align → learn → reproduce → simulate.

:func:`run` wires them for a task file with a simulated scene (the thesis tasks of chapter 6 or
your own, docs/tutorial.md), as ``dbnimit demo`` does; each stage is also a plain function over plain data, so a script (or a
test) can stop after any of them or feed its own data in: demonstrations from a folder
(``demos_from``), the synthetic task-space demonstrations (``synthetic=True``), or
ground truth without rendering (``render=False``). :func:`write_outputs` writes the figures, the
GIF and ``summary.json``.
"""

from __future__ import annotations

import time
from contextlib import contextmanager
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Iterator

import numpy as np

from .errors import ConfigError

__all__ = ["STAGES", "PipelineResult", "Timer", "demonstrate_stage", "render_stage", "perceive_stage",
           "prepare_stage", "align_stage", "learn_stage", "skill_from", "reproduce_stage", "simulate_stage",
           "run", "write_outputs", "summary"]

STAGES = ("demonstrate", "render", "perceive", "align", "learn", "reproduce", "simulate")
"""The stages of the chain, in order (their seconds are in ``summary.json`` under ``stages``)."""



class Timer:
    """Seconds per named stage (``timer.seconds``), measured with :func:`time.perf_counter`."""

    def __init__(self) -> None:
        self.seconds: dict[str, float] = {}

    @contextmanager
    def stage(self, name: str) -> Iterator[None]:
        """Time the enclosed block as stage ``name`` (added to any earlier time of that stage)."""
        start = time.perf_counter()
        try:
            yield
        finally:
            self.seconds[name] = self.seconds.get(name, 0.0) + time.perf_counter() - start


def _bar(iterable, desc: str, progress: bool, total: int | None = None):
    if not progress:
        return iterable
    from tqdm import tqdm

    return tqdm(iterable, desc=f"{desc:<11}", total=total, unit="step", leave=True)


def demonstrate_stage(task, n_demos: int, seed: int, progress: bool = True) -> list:
    """Ground-truth demonstrations of the task file's demonstrator (:func:`dbnimit.demonstrator.demonstrate`),
    named ``<task>_00``, ``<task>_01``, ... (runs and their ``truth`` alike, so they save side by side);
    ``task`` is a Task, a shipped name or a task file."""
    from dataclasses import replace

    from .demonstrator import demonstrate
    from .demonstrator.tasks import demonstrator_of

    task, spec = demonstrator_of(task)
    runs = []
    if spec.script is None:   # keyframes: one call draws the contexts in turn
        runs = demonstrate(task, n_demos, seed=seed, render=False, progress=False)
    else:
        for k in _bar(range(n_demos), "demonstrate", progress):
            runs.extend(demonstrate(task, 1, seed=seed * 1000 + k, render=False, progress=False))
    for k, r in enumerate(runs):   # each run was demonstration 0 of its own call: name run and truth alike
        r.name = f"{task.name}_{k:02d}"
        r.truth = replace(r.truth, name=r.name)
    return runs


def render_stage(runs: list, fps: float = 5.0, width: int | None = None, height: int | None = None,
                 progress: bool = True) -> None:
    """Camera frames of every run at ``fps`` (thesis §6.1.1 recorded at 5 fps), in place."""
    from . import robots
    from .demonstrator import default_camera
    from .demonstrator.scene import render_run

    chain = robots.load("hal")
    for run in _bar(runs, "render", progress):
        if width and height:
            run.camera = default_camera(run.spec or run.task, width, height)
        render_run(run, chain, fps)


def perceive_stage(runs: list, progress: bool = True) -> tuple[list, dict[str, float]]:
    """Demonstrations recovered from the frames by perception, the median perception errors and the orientation
    flips (effector and objects, summed over the demonstrations)."""
    from .demonstrator import perceive, perception_error

    demos, errors = [], []
    for run in _bar(runs, "perceive", progress):
        demo = perceive(run)
        demos.append(demo)
        errors.append(perception_error(run, demo))
    keys = ("position_error_mm_median", "angle_error_deg_median", "joint_error_deg_median")
    medians = {k: float(np.nanmedian([e[k] for e in errors])) for k in keys}
    return demos, {**medians, "orientation_flips": int(sum(sum(e["orientation_flips"].values()) for e in errors))}


def prepare_stage(task, demos: list) -> list:
    """The demonstrations with their effector as the robot's tool (:mod:`dbnimit.execution.retarget`); ``task``
    (a Task, a shipped name or a task file) is the one whose demonstrator made them."""
    from .execution.retarget import retarget
    from .task import Task

    task = task if isinstance(task, Task) else Task.load(task)   # read once, not once per demonstration
    return [retarget(d, task) for d in demos]


def align_stage(task, demos: list, progress: bool = True) -> list:
    """The demonstrations on one time axis as the task's ``alignment`` says (thesis §4.2)."""
    from .learning.pipeline import align_for_task

    for _ in _bar(range(1), "align", progress):
        aligned = align_for_task(task, demos)
    return aligned


def learn_stage(task, aligned: list, progress: bool = True):
    """The skill (thesis §5.3) from demonstrations already aligned by :func:`align_stage`."""
    from dataclasses import replace

    from .learning import learn
    from .task import AlignmentSpec

    unaligned_task = replace(task, alignment=AlignmentSpec(method="none", signals=task.alignment.signals))
    for _ in _bar(range(1), "learn", progress):
        skill = learn(unaligned_task, aligned)
    skill.task = task  # the skill file records the task as written (its alignment was done above)
    return skill


def skill_from(task, task_name, demos: list, progress: bool = True):
    """The skill of ``demos`` for ``task``: retargeted as ``task_name``'s demonstrator says (a Task, a shipped name
    or a task file: the task demonstrated, a sub-action's whole task), aligned and learned (:func:`prepare_stage`,
    :func:`align_stage`, :func:`learn_stage`) in one call, for callers that do not time the stages apart."""
    return learn_stage(task, align_stage(task, prepare_stage(task_name, demos), progress), progress)


def reproduce_stage(skill, context, method: str = "batch", progress: bool = True, robot: str | None = None):
    """The Plan in ``context``'s scene on ``robot`` (None: the skill's task's robot; the task's reproduction
    settings; the learned grasp reaches the factors through ``settings.extra`` and the executor through
    ``plan.extras["grasp"]``)."""
    from .reproduction import reproduce

    from .checks import check_room_for_the_task

    robot = skill.task.robot if robot is None else robot
    scene = context.scene(robot=robot)
    check_room_for_the_task(context, f"{context.task} ({context.label})", robot, scene.start_q)   # before solving
    for _ in _bar(range(1), "reproduce", progress):
        plan = reproduce(skill, scene, method=method, robot=robot, context=context)
    plan.extras["robot"] = robot   # the plan file names its robot (dbnimit simulate runs it there)
    if skill.grasp is not None:
        plan.extras["grasp"] = np.asarray(skill.grasp, float)
    return plan


def simulate_stage(plan, context, video: bool = True, progress: bool = True, robot: str | None = None):
    """The plan executed on ``robot`` (default: the one the plan names, else the task's) in PyBullet, and its
    success measured there (:mod:`dbnimit.execution`)."""
    from .execution import evaluate, execute
    from .execution.execute import default_camera

    for _ in _bar(range(1), "simulate", progress):
        camera = default_camera(context) if video else None
        if robot is None and isinstance(plan.extras.get("robot"), str):
            robot = plan.extras["robot"]
        execution = execute(plan, context, camera=camera, robot=robot)
        outcome = evaluate(execution)
    return execution, outcome


@dataclass
class PipelineResult:
    """Everything one run of the chain produced (see :func:`run`)."""

    task_name: str
    method: str
    context: Any
    runs: list
    demos: list
    skill: Any
    plan: Any
    execution: Any
    outcome: Any
    stages: dict[str, float]
    perception: dict[str, float] | None
    source: str
    files: dict[str, str] = field(default_factory=dict)
    truth_outcome: Any = None   # the same reproduction learned from the ground truth (rendered runs only)

    @property
    def seconds_total(self) -> float:
        """Sum of the stage times (s)."""
        return float(sum(self.stages.values()))


def run(task_name="pick_and_place", method: str = "batch", n_demos: int | None = None, seed: int = 0,
        render: bool = True, synthetic: bool = False, demos_from: str | Path | None = None,
        context=None, video: bool = True, progress: bool = True, fps: float = 5.0,
        resolution: tuple[int, int] | None = None, compare_truth: bool = True,
        robot: str | None = None) -> PipelineResult:
    """Run the chain for ``task_name`` (a shipped name, a task file or a Task with a simulated scene and a
    demonstrator) and return what every stage produced, with its seconds.

    Demonstrations come from the task file's demonstrator (rendered and perceived unless ``render=False``),
    from a folder (``demos_from``) or from :mod:`dbnimit.execution.synthetic` (``synthetic=True``);
    the reproduction is in ``context`` (default: the task's :func:`default_context`) with ``method``.
    With rendered demonstrations and ``compare_truth``, the same skill is also learned from their
    ground truth and executed (untimed, ``truth_outcome``): what perception costs the task. ``robot``
    (a profile name, docs/robots.md) replaces the task file's ``robot:``.
    """
    from .execution import default_context
    from dataclasses import replace

    from .execution.contexts import task_of

    task = task_of(task_name)
    task_name = task.name
    if n_demos is None and demos_from is None:
        n_demos = task.demonstrator.demos if task.demonstrator is not None else 4
    n_demos = 4 if n_demos is None else int(n_demos)
    if n_demos < 1:
        raise ConfigError(f"--demos: expected at least 1 demonstration, got {n_demos}")
    context = default_context(task) if context is None else context
    timer = Timer()
    runs: list = []
    perception = None
    if demos_from is not None:
        from .demonstration import load_demonstrations

        with timer.stage("demonstrate"):
            demos = load_demonstrations(demos_from)
        source = f"folder {demos_from}"
    elif synthetic:
        from .execution.synthetic import synthetic_demonstrations

        with timer.stage("demonstrate"):
            demos = synthetic_demonstrations(task, n_demos, seed=seed)
        source = "synthetic task-space demonstrations"
    else:
        with timer.stage("demonstrate"):
            runs = demonstrate_stage(task, n_demos, seed, progress)
        if render and runs and runs[0].camera is None:
            render = False              # keyframe demonstrations: no HAL body to render
        if render:
            with timer.stage("render"):
                render_stage(runs, fps, *(resolution or (None, None)), progress=progress)
            with timer.stage("perceive"):
                demos, perception = perceive_stage(runs, progress)
            source = "HAL demonstrator, rendered and perceived"
        else:
            demos = [r.truth for r in runs]
            source = "HAL demonstrator, ground truth" if runs[0].camera is not None else "keyframe demonstrator (task file)"
    for name in STAGES[:3]:
        timer.seconds.setdefault(name, 0.0)
    with timer.stage("align"):
        demos = prepare_stage(task, demos)
        aligned = align_stage(task, demos, progress)
    robot = task.robot if robot is None else robot
    with timer.stage("learn"):
        skill = learn_stage(task, aligned, progress)
        # the skill is in task space: the robot it is for is recorded, not learned (the context keeps the task's
        # start, whose IK seed is the task file's robot's; another robot starts from its profile's home)
        if robot != skill.task.robot:   # the file's start.ik_seed is its own robot's
            skill.task = replace(skill.task, robot=robot, start=replace(skill.task.start, ik_seed=None))
    with timer.stage("reproduce"):
        plan = reproduce_stage(skill, context, method, progress)
    with timer.stage("simulate"):
        execution, outcome = simulate_stage(plan, context, video, progress, robot=robot)
    truth_outcome = None
    if runs and render and compare_truth:
        truth_skill = skill_from(task, task, [r.truth for r in runs], progress=False)
        _, truth_outcome = simulate_stage(reproduce_stage(truth_skill, context, method, False, robot=robot), context,
                                          False, False, robot=robot)
    return PipelineResult(task_name=task_name, method=method, context=context, runs=runs, demos=demos, skill=skill,
                          plan=plan, execution=execution, outcome=outcome, stages=dict(timer.seconds),
                          perception=perception, source=source, truth_outcome=truth_outcome)


def _plot_trajectory(result: PipelineResult, path: Path) -> Path:
    """Planned effector vs the simulated tip over time, one panel per coordinate, and the grasp."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from .fileio import atomic_write

    plan, ex = result.plan, result.execution
    fig, axes = plt.subplots(4, 1, figsize=(7, 8), sharex=True)
    scale = ex.t[-1] / plan.t[-1] if plan.t[-1] > 0 else 1.0
    # each plan slice at the moment the executed motion passed it (execution pauses to settle and grasp)
    when = ex.slice_times if getattr(ex, "slice_times", None) is not None else plan.t * scale
    for k, ax in enumerate(axes[:3]):
        ax.plot(when, plan.effector[:, k], color="tab:blue", lw=1.6, label="plan (at the executed slice)")
        ax.plot(ex.t, ex.tip[:, k, 3], color="tab:orange", lw=1.0, label="simulated tip")
        ax.set_ylabel(f"{'xyz'[k]} [m]")
    axes[0].set_title(f"{result.task_name}: effector trajectory ({result.method})")
    axes[0].legend(loc="best", fontsize="small")
    grasp = plan.extras.get("grasp")
    if grasp is not None:
        axes[3].plot(when, grasp, color="tab:green", label="learned grasp probability")
        axes[3].axhline(0.5, color="0.5", lw=0.8, ls="--")
    for e in ex.events:
        axes[3].axvline(e["time"], color="tab:red" if e["action"] == "grasp" else "tab:purple", lw=0.8)
    axes[3].set_ylabel("grasp")
    axes[3].set_xlabel("simulated time [s]")
    fig.tight_layout()
    atomic_write(path, lambda f: fig.savefig(f, format="png", dpi=100))
    plt.close(fig)
    return path


def summary(result: PipelineResult) -> dict[str, Any]:
    """The JSON-serialisable summary of a run (what ``summary.json`` holds)."""
    perception = result.perception or {}

    def number(v):
        return None if v is None or (isinstance(v, float) and not np.isfinite(v)) else float(v)

    metrics = {k: v for k, v in result.outcome.metrics.items() if k != "grasp_events"}
    return {
        "format": "dbnimit.demo_summary",
        "format_version": 1,
        "task": result.task_name,
        "robot": result.skill.task.robot,
        "method": result.method,
        "success": bool(result.outcome.success),
        "metrics": metrics,
        "grasp_events": result.execution.events,
        "seconds_total": result.seconds_total,
        "stages": {name: float(result.stages.get(name, 0.0)) for name in STAGES},
        "perception": {"position_error_mm_median": number(perception.get("position_error_mm_median")),
                       "angle_error_deg_median": number(perception.get("angle_error_deg_median")),
                       "joint_error_deg_median": number(perception.get("joint_error_deg_median")),
                       "orientation_flips": perception.get("orientation_flips")},
        "demonstrations": {"count": len(result.demos), "source": result.source},
        "plan": {"nll": float(result.plan.nll), "success": result.plan.success,
                 "verdict": result.plan.extras.get("verdict", ""),
                 "solve_seconds": float(result.plan.seconds), "time_scale": float(result.plan.time_scale),
                 "min_clearance_m": number(result.plan.min_clearance)},
        "ground_truth": None if result.truth_outcome is None else {
            "success": bool(result.truth_outcome.success),
            "metrics": {k: v for k, v in result.truth_outcome.metrics.items() if k != "grasp_events"}},
        "context": result.context.to_dict(),
        "files": result.files,
    }


def write_outputs(result: PipelineResult, out: str | Path) -> dict[str, str]:
    """Write constraint plots, the trajectory plot, the DBN figure, the GIF, the skill, the plan and
    ``summary.json`` into ``out``; returns name -> path (also stored in ``result.files``)."""
    from .commands.plot import plot_skill
    from .fileio import write_json
    from .inference.adapter import from_skill
    from .inference.dbn_figure import draw_dbn
    from .execution.plan_io import save_plan
    from .execution.scene_io import save_scene
    from .sim import save_video

    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    files: dict[str, str] = {}
    for k, p in enumerate(plot_skill(result.skill, out / "constraints")):
        files[f"constraint_{k}"] = str(p)
    files["trajectory"] = str(_plot_trajectory(result, out / "trajectory.png"))
    files["dbn"] = str(draw_dbn(from_skill(result.skill, result.context.scene(robot=result.skill.task.robot)),
                                out / "dbn.png"))
    if result.execution.frames:
        files["video"] = str(save_video(result.execution.frames, out / "reproduction.gif", fps=12))
        from .sim.video import mp4_available

        if mp4_available():                      # the optional extra dbnimit[video]
            files["video_mp4"] = str(save_video(result.execution.frames, out / "reproduction.mp4", fps=12))
    files["skill"] = str(result.skill.save(out / f"{result.task_name}.skill.npz"))
    files["plan"] = str(save_plan(out / "plan.npz", result.plan))
    files["scene"] = str(save_scene(out / "scene.yaml", result.context))
    result.files = files
    files["summary"] = str(out / "summary.json")
    write_json(out / "summary.json", summary(result))
    return files
