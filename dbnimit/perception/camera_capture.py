"""Frames from a live camera (OpenCV ``VideoCapture``) for ``dbnimit record --camera N``.

:func:`camera_frames` yields (time, BGR image, label) like :func:`dbnimit.perception.record.iter_frames`,
so the same :func:`~dbnimit.perception.record.record_frames` turns them into a demonstration. Frames are
stamped with the wall clock since the first frame (a webcam's nominal rate is rarely its real one), or
at a fixed ``fps`` when one is given. Recording stops after ``seconds``, after ``max_frames``, or when
the user presses q or Esc in the preview window.

The preview (:class:`Preview`) shows each frame with the detected markers outlined and their ids, and
which compounds of the marker map are in view. It opens only where a display exists and OpenCV was
built with its GUI (``opencv-python``; the headless wheel dbnimit depends on has none): otherwise the
recording runs without a window and :func:`preview_unavailable` says why.
"""

from __future__ import annotations

import os
import sys
import time
from typing import Callable, Iterator

import cv2
import numpy as np

from ..errors import ConfigError, DataError
from .camera_model import CameraIntrinsics
from .marker_map import MarkerMap

__all__ = ["camera_frames", "open_camera", "record_camera", "Preview", "draw_overlay", "preview_unavailable", "WINDOW"]

WINDOW = "dbnimit record"
_QUIT_KEYS = {ord("q"), ord("Q"), 27}


def open_camera(device: int | str, intrinsics: CameraIntrinsics) -> cv2.VideoCapture:
    """The opened camera ``device`` (an index, or a video file / stream URL), asked for the intrinsics' size."""
    capture = cv2.VideoCapture(device)
    if not capture.isOpened():
        capture.release()
        raise ConfigError(f"--camera {device}: no camera could be opened there (OpenCV VideoCapture); "
                          "expected the index of a connected camera, 0 for the first")
    capture.set(cv2.CAP_PROP_FRAME_WIDTH, intrinsics.width)
    capture.set(cv2.CAP_PROP_FRAME_HEIGHT, intrinsics.height)
    return capture


def preview_unavailable() -> str | None:
    """Why no preview window can open here (no display; OpenCV without GUI), or None when one can."""
    if sys.platform.startswith("linux") and not (os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY")):
        return "no display (DISPLAY is not set)"
    try:
        cv2.namedWindow(WINDOW, cv2.WINDOW_AUTOSIZE)
        cv2.destroyWindow(WINDOW)
    except cv2.error:
        return "this OpenCV build has no GUI (the headless wheel); pip install opencv-python for the window"
    return None


def draw_overlay(image: np.ndarray, marker_map: MarkerMap) -> tuple[np.ndarray, list[str]]:
    """A copy of ``image`` with every detected marker of the map's dictionary outlined and labelled, and the
    names of the compounds with at least one marker in view (listed in the image's top-left corner)."""
    canvas = image.copy() if image.ndim == 3 else cv2.cvtColor(image, cv2.COLOR_GRAY2BGR)
    detector = cv2.aruco.ArucoDetector(marker_map.dictionary, cv2.aruco.DetectorParameters())
    corners, ids, _ = detector.detectMarkers(canvas)
    seen_ids = set() if ids is None else {int(i) for i in ids.ravel()}
    if ids is not None:
        cv2.aruco.drawDetectedMarkers(canvas, corners, ids, (0, 255, 0))
    names = [name for name, c in marker_map.compounds.items() if seen_ids & set(c.marker_ids)]
    text = "in view: " + (", ".join(names) if names else "no compound") + "   (q: stop)"
    cv2.putText(canvas, text, (8, 22), cv2.FONT_HERSHEY_SIMPLEX, 0.6, (0, 0, 0), 3, cv2.LINE_AA)
    cv2.putText(canvas, text, (8, 22), cv2.FONT_HERSHEY_SIMPLEX, 0.6, (0, 255, 255), 1, cv2.LINE_AA)
    return canvas, names


class Preview:
    """The live window: :meth:`show` draws the overlay and returns False once the user asked to stop."""

    def __init__(self, marker_map: MarkerMap) -> None:
        self.marker_map = marker_map
        cv2.namedWindow(WINDOW, cv2.WINDOW_AUTOSIZE)

    def show(self, image: np.ndarray) -> bool:
        canvas, _ = draw_overlay(image, self.marker_map)
        cv2.imshow(WINDOW, canvas)
        key = cv2.waitKey(1) & 0xFF
        closed = cv2.getWindowProperty(WINDOW, cv2.WND_PROP_VISIBLE) < 1
        return key not in _QUIT_KEYS and not closed

    def close(self) -> None:
        try:
            cv2.destroyWindow(WINDOW)
            cv2.waitKey(1)
        except cv2.error:
            pass


def camera_frames(device: int | str, intrinsics: CameraIntrinsics, seconds: float | None = None,
                  max_frames: int | None = None, fps: float | None = None, preview: Preview | None = None,
                  clock: Callable[[], float] = time.monotonic) -> Iterator[tuple[float, np.ndarray, str]]:
    """(time s, BGR image, label) of each frame the camera delivers until ``seconds`` / ``max_frames`` / the
    preview's q key; a camera that stops delivering frames ends the recording (a DataError before any frame)."""
    if seconds is not None and not seconds > 0:
        raise ConfigError(f"--seconds: expected a positive duration, got {seconds}")
    if fps is not None and not (np.isfinite(fps) and fps > 0):
        raise ConfigError(f"--fps: expected a positive frame rate, got {fps!r}")
    capture = open_camera(device, intrinsics)
    start = None
    k = 0
    try:
        while max_frames is None or k < max_frames:
            ok, image = capture.read()
            if not ok:
                if k == 0:
                    raise DataError(f"--camera {device}: the camera opened but delivered no frame")
                break
            now = clock()
            start = now if start is None else start
            t = k / fps if fps is not None else now - start
            if seconds is not None and t > seconds:
                break
            yield t, image, f"camera{device}#{k}"
            k += 1
            if preview is not None and not preview.show(image):
                break
    finally:
        capture.release()
        if preview is not None:
            preview.close()


def record_camera(device: int | str, intrinsics: CameraIntrinsics, marker_map: MarkerMap,
                  world_T_camera: np.ndarray | None = None, seconds: float | None = None, fps: float | None = None,
                  max_frames: int | None = None, preview: bool | None = None, name: str | None = None, **options):
    """One demonstration recorded live from ``device`` (:func:`camera_frames` into
    :func:`~dbnimit.perception.record.record_frames`). ``preview``: None opens the window where one can open,
    False never, True requires it. Without a window, ``seconds`` or ``max_frames`` must bound the recording."""
    import datetime

    from .record import record_frames

    why = preview_unavailable() if preview is not False else "not asked for"
    if preview is True and why is not None:
        raise ConfigError(f"--camera {device}: preview window: {why}")
    if why is not None and seconds is None and max_frames is None:
        raise ConfigError(f"--camera {device}: --seconds: expected a duration, since no preview window can open "
                          f"to stop the recording ({why})")
    if why is not None and preview is None:
        print(f"dbnimit record: no preview window ({why}); recording {seconds} s", file=sys.stderr)
    window = Preview(marker_map) if why is None else None
    stamp = datetime.datetime.now().strftime("%Y%m%d-%H%M%S")
    frames = camera_frames(device, intrinsics, seconds=seconds, max_frames=max_frames, fps=fps, preview=window)
    return record_frames(frames, intrinsics, marker_map, world_T_camera, name or f"camera{device}-{stamp}",
                         metadata={"source": f"camera {device}"}, **options)
