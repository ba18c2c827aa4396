"""``dbnimit record --camera N``: the live-capture loop, its stop rules and the marker overlay.

No webcam here: OpenCV's VideoCapture reads a video file through the same interface as a camera, so
the capture loop runs on a recorded take of synthetic ArUco frames (camera stand-in).
"""

from __future__ import annotations

import itertools

import cv2
import numpy as np
import pytest

from dbnimit.cli import main
from dbnimit.errors import ConfigError
from dbnimit.perception.camera_capture import camera_frames, draw_overlay, record_camera
from dbnimit.perception.camera_model import CameraIntrinsics
from dbnimit.perception.marker_map import MarkerMap
from dbnimit.perception.synthetic import look_at, render_compounds
from dbnimit.poses import pose_to_matrix

K = CameraIntrinsics(fx=554.0, fy=554.0, cx=319.5, cy=239.5, width=640, height=480)
HAND = {"dictionary": "DICT_4X4_50", "marker_length": 0.05, "effector": "hand",
        "compounds": {"hand": {"box": {"half_extents": [0.04, 0.04, 0.04],
                                       "faces": {"+y": 8, "-y": 9, "+z": 10, "-z": 11, "+x": 12}}}}}
CAMERA = look_at([0.35, -0.8, 1.15], [0.35, 0.0, 1.0])


def _hand_positions(n: int) -> np.ndarray:
    s = np.linspace(0.0, 1.0, n)
    return np.column_stack([0.25 + 0.2 * s, 0.05 * np.sin(np.pi * s), 1.0 + 0.05 * s])


@pytest.fixture(scope="module")
def take(tmp_path_factory):
    """A 12-frame MJPG video of the hand compound moving 20 cm to the right."""
    marker_map = MarkerMap.from_dict(HAND)
    path = tmp_path_factory.mktemp("camera") / "take.avi"
    writer = cv2.VideoWriter(str(path), cv2.VideoWriter_fourcc(*"MJPG"), 10.0, (640, 480))
    assert writer.isOpened(), "OpenCV's MJPG writer (built into every OpenCV wheel)"
    positions = _hand_positions(12)
    for p in positions:
        pose = pose_to_matrix(p, [0.0, 0.0, 0.38268343, 0.92387953])
        image = render_compounds(K, CAMERA, [(marker_map.compounds["hand"], pose)], marker_map.dictionary)
        writer.write(cv2.cvtColor(image, cv2.COLOR_GRAY2BGR))
    writer.release()
    return path, positions, marker_map


def test_recording_from_the_capture_stream(take):
    path, positions, marker_map = take
    rec = record_camera(str(path), K, marker_map, CAMERA, fps=10.0, max_frames=12, preview=False)
    demo = rec.demonstration
    assert demo.length == 12 and np.allclose(demo.t, np.arange(12) / 10.0)
    error = np.linalg.norm(demo.effector.position - positions, axis=1)
    assert np.median(error) < 0.02, error
    assert demo.metadata["source"] == f"camera {path}" and demo.name.startswith("camera")


def test_capture_stops_after_the_given_seconds_of_wall_clock(take):
    path, _, _ = take
    ticks = itertools.count(start=100.0, step=0.1)           # a clock advancing 0.1 s per frame
    frames = list(camera_frames(str(path), K, seconds=0.35, clock=lambda: next(ticks)))
    assert [round(t, 6) for t, _, _ in frames] == [0.0, 0.1, 0.2, 0.3]
    assert all(img.shape == (480, 640, 3) for _, img, _ in frames)


def test_overlay_outlines_the_markers_and_names_the_compounds(take):
    path, _, marker_map = take
    (_, image, _), = camera_frames(str(path), K, max_frames=1)
    canvas, names = draw_overlay(image, marker_map)
    assert names == ["hand"]
    green = (canvas[..., 1] == 255) & (canvas[..., 0] == 0) & (canvas[..., 2] == 0)
    assert green.sum() > 100 and not ((image[..., 1] == 255) & (image[..., 0] == 0)).any()
    blank, none = draw_overlay(np.full((480, 640, 3), 200, np.uint8), marker_map)
    assert none == [] and not ((blank[..., 1] == 255) & (blank[..., 0] == 0) & (blank[..., 2] == 0)).any()


def test_camera_errors(tmp_path, take, capsys, monkeypatch):
    _, _, marker_map = take
    with pytest.raises(ConfigError, match=r"--camera .*missing.avi: no camera could be opened"):
        list(camera_frames(str(tmp_path / "missing.avi"), K, max_frames=1))
    monkeypatch.delenv("DISPLAY", raising=False)
    monkeypatch.delenv("WAYLAND_DISPLAY", raising=False)
    with pytest.raises(ConfigError, match=r"--seconds: expected a duration, since no preview window can open"):
        record_camera(0, K, marker_map)
    with pytest.raises(ConfigError, match=r"preview window: no display"):
        record_camera(0, K, marker_map, seconds=1.0, preview=True)
    code = main(["record", str(tmp_path), "--camera", "0", "--intrinsics", "k.yaml", "--markers", "m.yaml",
                 "-o", str(tmp_path / "out")])
    assert code == 2 and "not both or neither" in capsys.readouterr().err
