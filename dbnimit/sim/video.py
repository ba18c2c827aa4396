"""Collect rendered frames while the simulation runs, and save them as an animated GIF."""

from __future__ import annotations

import os
from pathlib import Path
from typing import Sequence

import numpy as np

from ..errors import ConfigError
from ..fileio import atomic_write

__all__ = ["Recorder", "save_video"]


class Recorder:
    """Frames of one camera, captured by :class:`~dbnimit.sim.World` every ``every`` physics steps.

    Use as a context manager around the motion to record: ``with world.record(cam) as rec: ...``;
    ``rec.frames`` is a list of (H, W, 3) uint8 RGB images.
    """

    def __init__(self, world, camera, every: int) -> None:
        if int(every) < 1:
            raise ConfigError(f"record every: expected a positive number of physics steps, got {every}")
        self.world = world
        self.camera = camera
        self.every = int(every)
        self.frames: list[np.ndarray] = []
        self._steps = 0

    def on_step(self) -> None:
        """Called by the world after each physics step; renders a frame every ``every`` steps."""
        if self._steps % self.every == 0:
            self.frames.append(self.world.render(self.camera))
        self._steps += 1

    def stop(self) -> None:
        """Stop capturing frames (the frames stay available)."""
        self.world._stop_recording(self)

    def __enter__(self) -> Recorder:
        return self

    def __exit__(self, *exc) -> None:
        self.stop()


def save_video(frames: Sequence[np.ndarray], path: str | os.PathLike, fps: float = 15.0) -> Path:
    """Write ``frames`` ((H, W, 3) uint8 RGB, all one size) as a looping animated GIF, atomically."""
    from PIL import Image

    path = Path(path)
    if path.suffix.lower() != ".gif":
        raise ConfigError(f"{path}: only animated GIF is supported; expected a path ending in .gif")
    if len(frames) == 0:
        raise ConfigError(f"{path}: frames: expected at least one frame")
    if not fps > 0:
        raise ConfigError(f"{path}: fps: expected a positive frame rate, got {fps}")
    first = np.asarray(frames[0])
    images = []
    for k, frame in enumerate(frames):
        frame = np.asarray(frame)
        if frame.shape != first.shape or frame.ndim != 3 or frame.shape[2] != 3:
            raise ConfigError(f"{path}: frames[{k}]: expected shape {first.shape} (H, W, 3), got {frame.shape}")
        images.append(Image.fromarray(np.ascontiguousarray(frame, dtype=np.uint8)))
    duration_ms = max(int(round(1000.0 / fps)), 10)
    return atomic_write(
        path,
        lambda f: images[0].save(f, format="GIF", save_all=True, append_images=images[1:], duration=duration_ms, loop=0),
    )
