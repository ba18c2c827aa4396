"""Collect rendered frames while the simulation runs, and save them as an animated GIF or an MP4 video.

GIF needs Pillow (a dependency); MP4 (H.264) needs the optional extra ``pip install 'dbnimit[video]'``
(imageio and its ffmpeg plugin imageio-ffmpeg, which ships an ffmpeg binary; docs/simulation.md).
"""

from __future__ import annotations

import os
from pathlib import Path
from typing import Sequence

import numpy as np

from ..errors import ConfigError
from ..fileio import atomic_write

__all__ = ["Recorder", "save_video", "mp4_available", "VIDEO_SUFFIXES"]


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


VIDEO_SUFFIXES = (".gif", ".mp4")


def mp4_available() -> bool:
    """True when MP4 can be written (imageio with imageio-ffmpeg installed)."""
    import importlib.util

    return all(importlib.util.find_spec(m) is not None for m in ("imageio", "imageio_ffmpeg"))


def _checked(frames: Sequence[np.ndarray], path: Path) -> list[np.ndarray]:
    if len(frames) == 0:
        raise ConfigError(f"{path}: frames: expected at least one frame")
    first = np.asarray(frames[0])
    out = []
    for k, frame in enumerate(frames):
        frame = np.asarray(frame)
        if frame.shape != first.shape or frame.ndim != 3 or frame.shape[2] != 3:
            raise ConfigError(f"{path}: frames[{k}]: expected shape {first.shape} (H, W, 3), got {frame.shape}")
        out.append(np.ascontiguousarray(frame, dtype=np.uint8))
    return out


def save_video(frames: Sequence[np.ndarray], path: str | os.PathLike, fps: float = 15.0) -> Path:
    """Write ``frames`` ((H, W, 3) uint8 RGB, all one size) atomically: a looping animated GIF for ``.gif``,
    an H.264 MP4 (yuv420p, plays in browsers) for ``.mp4``."""
    path = Path(path)
    suffix = path.suffix.lower()
    if suffix not in VIDEO_SUFFIXES:
        raise ConfigError(f"{path}: expected a path ending in .gif or .mp4")
    if not fps > 0:
        raise ConfigError(f"{path}: fps: expected a positive frame rate, got {fps}")
    images = _checked(frames, path)
    if suffix == ".mp4":
        return _save_mp4(images, path, fps)
    from PIL import Image

    pil = [Image.fromarray(frame) for frame in images]
    duration_ms = max(int(round(1000.0 / fps)), 10)
    return atomic_write(
        path,
        lambda f: pil[0].save(f, format="GIF", save_all=True, append_images=pil[1:], duration=duration_ms, loop=0),
    )


def _save_mp4(frames: list[np.ndarray], path: Path, fps: float) -> Path:
    """H.264 through imageio's ffmpeg plugin, written in a private temporary folder and then moved into place
    atomically (ffmpeg writes to a file name, not to an open file)."""
    import tempfile

    from ..fileio import atomic_write_bytes

    if not mp4_available():
        raise ConfigError(f"{path}: MP4 needs imageio and imageio-ffmpeg; install them with "
                          "pip install 'dbnimit[video]' (or write a .gif)")
    import imageio.v2 as imageio

    h, w = frames[0].shape[:2]
    if h % 2 or w % 2:                     # yuv420p needs even sizes: repeat the last row / column
        frames = [np.pad(f, ((0, h % 2), (0, w % 2), (0, 0)), mode="edge") for f in frames]
    with tempfile.TemporaryDirectory(prefix="dbnimit-video-") as folder:
        tmp = Path(folder) / "video.mp4"
        writer = imageio.get_writer(tmp, format="FFMPEG", mode="I", fps=float(fps), codec="libx264",
                                    pixelformat="yuv420p", macro_block_size=1, ffmpeg_log_level="error")
        try:
            for frame in frames:
                writer.append_data(frame)
        finally:
            writer.close()
        return atomic_write_bytes(path, tmp.read_bytes())
