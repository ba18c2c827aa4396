"""Demonstrations by the synthetic demonstrator: script -> HAL motion -> ground truth (+ camera frames).

:func:`demonstrate` draws each demonstration's context from the seed, realises its script at the
recording rate (HAL joints by IK, objects moved kinematically with the hand) and keeps the ground
truth as a :class:`dbnimit.Demonstration`; with ``render=True`` it also replays the motion in a
PyBullet :class:`dbnimit.sim.World` with marker-textured bodies and renders camera frames at
``fps`` for perception (:func:`dbnimit.demonstrator.perceive`).
"""

from __future__ import annotations

import numpy as np

from ..errors import ConfigError
from ..sim.camera import Camera
from .markers import hal_boxes, marker_map, object_boxes
from .run import DemoRun
from .script import realise
from .tasks import demonstrator_of, task_module

__all__ = ["DemoRun", "demonstrate", "DEFAULT_RATE", "DEFAULT_FPS", "DEFAULT_RESOLUTION", "default_camera"]

DEFAULT_RATE = 50.0          # Hz, ground truth
DEFAULT_FPS = 5.0            # camera frames per second, as in the thesis (§6.1.1)
DEFAULT_RESOLUTION = (480, 360)


def default_camera(task, width: int = DEFAULT_RESOLUTION[0], height: int = DEFAULT_RESOLUTION[1]) -> Camera:
    """The task file's ``demonstrator.camera`` (for the thesis tasks front-right of the demonstrator at the
    table, behind-right of it for the whiteboard, whose corner markers face the demonstrator), or one from
    front-right of the table; ``task`` is a Task, a shipped name or a task file."""
    _, spec = demonstrator_of(task)
    c = spec.camera or {"eye": [0.95, -0.75, 1.38], "target": [0.33, -0.08, 0.92], "fov": 55.0}
    return Camera.look_at(eye=c["eye"], target=c["target"], width=width, height=height, fov=c["fov"])


def demonstrate(task, n_demos: int | None = None, seed: int = 0, render: bool = False,
                camera: Camera | None = None, fps: float = DEFAULT_FPS, progress: bool = True,
                rate: float = DEFAULT_RATE) -> list[DemoRun]:
    """``n_demos`` demonstrations of ``task`` (a Task, shipped name or task file; default: its file's
    ``demonstrator.demos``), reproducible from ``seed``; ``render=True`` adds camera frames at ``fps`` from
    ``camera`` (default: the task's). A task demonstrated by ``keyframes`` is demonstrated in the tool's task
    space (:mod:`dbnimit.demonstrator.keyframes`; no HAL body, no frames)."""
    spec_task, spec = demonstrator_of(task)
    if spec.script is None:
        from .keyframes import demonstrate_keyframes

        if render:
            raise ConfigError(f"{spec_task.source or spec_task.name}: demonstrator: keyframe demonstrations are made "
                              f"in the tool's task space without a HAL body; they cannot be rendered (no --images)")
        return demonstrate_keyframes(spec_task, n_demos, seed)
    module = task_module(spec_task)
    task = spec_task.name
    n_demos = spec.demos if n_demos is None else int(n_demos)
    if n_demos < 1:
        raise ConfigError(f"n_demos: expected at least 1 demonstration, got {n_demos}")
    if not (np.isfinite(fps) and fps > 0):
        raise ConfigError(f"fps: expected a positive frame rate, got {fps!r}")
    import dbnimit.robots as robots

    chain = robots.load("hal")
    camera = default_camera(spec_task) if camera is None else camera
    if not isinstance(camera, Camera):
        raise ConfigError(f"camera: expected a dbnimit.sim.Camera, got {type(camera).__name__}")
    seeds = np.random.SeedSequence(int(seed)).spawn(n_demos)
    runs = []
    iterator = range(n_demos)
    if progress:
        from tqdm import tqdm

        iterator = tqdm(iterator, desc=f"demonstrate {task}", unit="demo")
    for k in iterator:
        context = module.sample_context(np.random.default_rng(seeds[k]))
        script = module.script(context)
        realisation = realise(script, chain, rate)
        name = f"{task}_{k:02d}"
        metadata = {"task": task, "seed": int(seed), "index": k, "context": context,
                    "source": "dbnimit.demonstrator (ground truth)", "rate_hz": float(rate)}
        truth = realisation.demonstration(name, metadata, grasp=script.grasp_signal)
        bodies = module.bodies(context)
        run = DemoRun(name=name, task=task, truth=truth, context=context, camera=camera,
                      marker_map=marker_map(hal_boxes() + object_boxes(bodies)),
                      realisation=realisation, bodies=bodies, spec=spec_task)
        if render:
            from .scene import render_run

            render_run(run, chain, fps)
        runs.append(run)
    return runs
