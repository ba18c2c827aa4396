"""``dbnimit bench sim``: cost of the PyBullet simulation wrapper on Zora with a table, a mug and an
obstacle — physics step rate (as a real-time factor), TinyRenderer frame time (as a multiple of one
physics step and of the 1/30 s a video frame covers), the overhead of recording a motion, collision
queries, and how closely the position controller tracks a limit-respecting move."""

from __future__ import annotations

import argparse
import time
from typing import Callable

import numpy as np

NAME = "sim"
HELP = "PyBullet wrapper: step rate, render time per frame, recording overhead, collision query, tracking error."

Q_START = np.array([0.0, 0.3, 0.0, 0.5, 0.0, 0.0])
Q_GOAL = np.array([1.0, 1.2, -0.5, 1.94, 0.5, 1.0])


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--repeat", type=int, default=5, help="median of N runs (default: %(default)s)")
    parser.add_argument("--record-every", type=int, default=8, help="physics steps per recorded frame (default: %(default)s)")


def _median_seconds(fn: Callable[[], object], repeat: int) -> float:
    times = []
    for _ in range(repeat):
        start = time.perf_counter()
        fn()
        times.append(time.perf_counter() - start)
    return float(np.median(times))


def _scene():
    from dbnimit.sim import World

    world = World("zora")
    world.add_table(position=[0.0, -0.9, 0.0])
    world.add_mug("mug", [0.0, -0.9, 0.63])
    world.add_sphere_obstacle([-0.5, 0.5, 1.5], 0.05)
    return world


def run(args: argparse.Namespace) -> int:
    from dbnimit.sim import Camera

    repeat = max(1, args.repeat)
    with _scene() as world:
        world.set_joint_positions(Q_START)
        world.step(240)
        step = _median_seconds(lambda: world.step(240), repeat) / 240
        print(f"physics step: {step * 1e6:.0f} us ({1 / step:.0f} steps/s, {world.timestep / step:.0f}x real time)")
        for width, height in ((320, 240), (640, 480)):
            cam = Camera.look_at([1.8, -1.2, 1.6], [0.3, 0.0, 0.7], width=width, height=height)
            frame = _median_seconds(lambda: world.render(cam), repeat)
            with_depth = _median_seconds(lambda: world.render(cam, depth=True), repeat)
            print(
                f"render {width}x{height}: {frame * 1e3:.1f} ms/frame = {frame / step:.0f} physics steps, "
                f"{frame * 30:.2f}x the 1/30 s of a video frame; with depth {with_depth / frame:.2f}x"
            )
        query = _median_seconds(world.in_collision, 10 * repeat)
        print(f"in_collision (table, floor, obstacle, base excluded): {query * 1e6:.0f} us = {query / step:.2f} physics steps")

        small = Camera.look_at([1.8, -1.2, 1.6], [0.3, 0.0, 0.7], width=320, height=240)

        def move(record: bool):
            world.set_joint_positions(Q_START)
            if record:
                with world.record(small, every=args.record_every):
                    return world.move_to(Q_GOAL)
            return world.move_to(Q_GOAL)

        plain = _median_seconds(lambda: move(False), repeat)
        recorded = _median_seconds(lambda: move(True), repeat)
        print(f"move_to (~1 s of motion): {plain * 1e3:.0f} ms; recording 320x240 every {args.record_every} steps: {recorded / plain:.1f}x slower")

        world.set_joint_positions(Q_START)
        from dbnimit.sim.profiles import trapezoidal_profile

        profile = trapezoidal_profile(Q_START, Q_GOAL, world.velocity_limits, world.acceleration_limits, world.timestep)
        errors = []
        for k in range(1, len(profile.t)):
            world.command(profile.q[k], profile.qd[k])
            world.step()
            errors.append(np.abs(world.joint_positions() - profile.q[k]))
        errors = np.array(errors)
        print(
            f"tracking error along the {profile.duration:.2f} s move (rad, per joint): "
            f"max {np.array2string(errors.max(axis=0), precision=4)}, median {np.array2string(np.median(errors, axis=0), precision=4)}"
        )
        world.execute(profile)
        print(f"final error after settling: {np.abs(world.joint_positions() - Q_GOAL).max() * 1e3:.2f} mrad")
    return 0
