"""``dbnimit calibrate``: camera intrinsics from photos, a video or a live camera of a printed board.

Writes the camera YAML that ``dbnimit record --intrinsics`` reads (fx, fy, cx, cy, width, height, dist), with
the fit's figures under ``calibration`` and, from a ChArUco board, the measured ``ink_spread`` that ``record``
uses to correct the markers' apparent size; prints the RMS reprojection error and each view's, and writes a
coverage picture. See docs/perception.md ("Calibrating a camera") for printing and measuring a board."""

from __future__ import annotations

import argparse
from pathlib import Path

NAME = "calibrate"
HELP = "Calibrate a camera from views of a printed ChArUco board or chessboard; writes the YAML record reads."

VIDEO_STEP = 10
"""Frames of a video between two views tried (consecutive frames show nearly the same view)."""
SAME_VIEW = 0.01
"""A video or camera view whose corners moved less than this fraction of the image width since the last view
kept is skipped as a repeat."""


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("sources", nargs="*", type=Path, metavar="IMAGES_OR_VIDEO",
                        help="folders of photos (every image in them) or video files showing the board")
    parser.add_argument("--camera", type=int, default=None, metavar="N",
                        help="take views live from camera N instead (one every --interval seconds for --seconds)")
    parser.add_argument("--seconds", type=float, default=30.0, help="with --camera: how long to take views (default 30)")
    parser.add_argument("--interval", type=float, default=1.0,
                        help="with --camera: seconds between two views tried (default 1)")
    parser.add_argument("--size", default=None, metavar="WxH", help="with --camera: ask the camera for this image size")
    parser.add_argument("--board", choices=("charuco", "chessboard"), required=True, help="kind of the printed board")
    parser.add_argument("--squares", required=True, metavar="COLSxROWS",
                        help="squares across and down the board, e.g. 7x5 (a chessboard's squares, not inner corners)")
    parser.add_argument("--square-length", type=float, required=True, metavar="M",
                        help="side of one square as printed, measured with a ruler (m)")
    parser.add_argument("--marker-length", type=float, default=None, metavar="M",
                        help="charuco: side of one marker's black square as printed (m)")
    parser.add_argument("--dictionary", default="DICT_4X4_50", help="charuco: ArUco dictionary (default %(default)s)")
    parser.add_argument("--first-id", type=int, default=0, help="charuco: id of the board's first marker (default 0)")
    parser.add_argument("--legacy", action="store_true",
                        help="charuco: OpenCV's pre-4.6 layout (boards from old OpenCV or calib.io with even rows)")
    parser.add_argument("--distortion", type=int, choices=(4, 5, 8), default=5,
                        help="distortion coefficients to fit: 4 (k1 k2 p1 p2), 5 (+ k3, default), 8 (rational)")
    parser.add_argument("--min-views", type=int, default=None, help="fewest usable views accepted (default 6)")
    parser.add_argument("--step", type=int, default=VIDEO_STEP, help="videos: try every STEP-th frame (default 10)")
    parser.add_argument("-o", "--out", type=Path, required=True, help="camera YAML to write")
    parser.add_argument("--coverage", type=Path, default=None,
                        help="coverage picture (PNG) to write (default: OUT with _coverage.png)")


def _squares(text: str) -> list[int]:
    from ..errors import ConfigError

    parts = text.lower().replace("×", "x").split("x")
    try:
        values = [int(p) for p in parts]
    except ValueError:
        values = []
    if len(values) != 2 or min(values) < 2:
        raise ConfigError(f"--squares: expected COLSxROWS such as 7x5 (each >= 2), got {text!r}")
    return values


def _views_from_frames(frames, spec, sequence: bool):
    """Board views (or (label, reason) for frames without one) and the image size; ``sequence``: skip repeats."""
    import numpy as np

    from ..errors import DataError
    from ..perception.calibration import detect_board_view

    size = None
    last = None
    for label, image in frames:
        h, w = image.shape[:2]
        if size is None:
            size = (w, h)
        elif size != (w, h):
            raise DataError(f"{label}: image is {w}x{h}, the first view was {size[0]}x{size[1]}; expected one camera "
                            "at one image size")
        view, why = detect_board_view(image, spec, label)
        if view is None:
            yield size, (label, why)
            continue
        if sequence and last is not None and len(last.object_points) == len(view.object_points) \
                and np.allclose(last.object_points, view.object_points):
            moved = float(np.mean(np.linalg.norm(last.image_points - view.image_points, axis=1)))
            if moved < SAME_VIEW * w:
                continue
        last = view
        yield size, view


def _source_frames(source: Path, step: int):
    from ..perception.record import iter_frames

    if source.is_dir():
        for _, image, label in iter_frames(source):
            yield f"{source.name}/{label}", image
        return
    for k, (_, image, label) in enumerate(iter_frames(source)):
        if k % step == 0:
            yield label, image


def _camera_frames(device: int, seconds: float, interval: float, size: str | None):
    import time

    import cv2

    from ..errors import ConfigError, DataError

    capture = cv2.VideoCapture(device)
    if not capture.isOpened():
        capture.release()
        raise ConfigError(f"--camera {device}: no camera could be opened there; expected the index of a connected "
                          "camera, 0 for the first")
    if size is not None:
        try:
            w, h = (int(v) for v in size.lower().split("x"))
        except ValueError:
            raise ConfigError(f"--size: expected WxH such as 1280x720, got {size!r}") from None
        capture.set(cv2.CAP_PROP_FRAME_WIDTH, w)
        capture.set(cv2.CAP_PROP_FRAME_HEIGHT, h)
    start = time.monotonic()
    next_view, k = 0.0, 0
    try:
        while time.monotonic() - start < seconds:
            ok, image = capture.read()
            if not ok:
                if k == 0:
                    raise DataError(f"--camera {device}: the camera opened but delivered no frame")
                break
            now = time.monotonic() - start
            if now >= next_view:
                next_view = now + interval
                yield f"camera{device}#{k}", image
            k += 1
    finally:
        capture.release()


def run(args: argparse.Namespace) -> int:
    import cv2
    import yaml

    from ..errors import ConfigError
    from ..fileio import atomic_write_bytes, check_output_file
    from ..perception.boards import BoardSpec
    from ..perception.calibration import MIN_VIEWS, calibrate, coverage_image

    check_output_file(args.out, "-o")
    coverage_path = args.coverage or args.out.with_name(args.out.stem + "_coverage.png")
    check_output_file(coverage_path, "--coverage")
    if (args.camera is None) == (not args.sources):
        raise ConfigError("IMAGES_OR_VIDEO / --camera: expected folders or videos, or --camera N, not both or neither")
    for src in args.sources:
        if not src.exists():
            raise ConfigError(f"{src}: IMAGES_OR_VIDEO: expected a folder of images or a video file, not found")
    if args.step < 1:
        raise ConfigError(f"--step: expected a positive number of frames, got {args.step}")
    if args.camera is not None and not (args.seconds > 0 and args.interval > 0):
        raise ConfigError("--seconds / --interval: expected positive durations")
    board = {"type": args.board, "squares": _squares(args.squares), "square_length": args.square_length}
    if args.board == "charuco":
        if args.marker_length is None:
            raise ConfigError("--marker-length: a charuco board needs its markers' side (m)")
        board.update(marker_length=args.marker_length, dictionary=args.dictionary, first_id=args.first_id,
                     legacy=args.legacy)
    spec = BoardSpec.from_dict(board, "command line", "--board")

    def frames():
        if args.camera is not None:
            yield from _camera_frames(args.camera, args.seconds, args.interval, args.size)
        for src in args.sources:
            yield from _source_frames(src, args.step)

    sequence = args.camera is not None or any(s.is_file() for s in args.sources)
    views, size = [], None
    for size, view in _views_from_frames(frames(), spec, sequence):
        views.append(view)
    if size is None:
        raise ConfigError("IMAGES_OR_VIDEO: no image found in the sources")
    result = calibrate(views, size, spec, distortion=args.distortion,
                       min_views=MIN_VIEWS if args.min_views is None else args.min_views)
    k = result.intrinsics
    print(f"{len(result.view_rms)} views used, {len(result.skipped)} skipped; image {k.width}x{k.height}")
    for label, why in result.skipped.items():
        print(f"  skipped {label}: {why}")
    print("| view | corners | tilt (deg) | RMS (px) |")
    print("|---|---|---|---|")
    for view in result.views:
        print(f"| {view.label} | {len(view.object_points)} | {result.tilts_deg[view.label]:.0f} | "
              f"{result.view_rms[view.label]:.3f} |")
    s = result.std
    print(f"fx {k.fx:.2f} +- {s['fx']:.2f}, fy {k.fy:.2f} +- {s['fy']:.2f}, cx {k.cx:.2f} +- {s['cx']:.2f}, "
          f"cy {k.cy:.2f} +- {s['cy']:.2f} px; dist {' '.join(f'{d:.4g}' for d in k.dist)}")
    print(f"reprojection RMS {result.rms:.3f} px; corners cover {100 * result.coverage:.0f} % of the image; "
          f"board normals spread over {result.tilt_spread_deg:.0f} deg")
    if result.ink_spread is not None:
        apparent = spec.marker_length - 2 * result.ink_spread
        print(f"ink spread {1e3 * result.ink_spread:.2f} mm per edge: the markers appear {1e3 * apparent:.2f} mm wide, "
              f"printed {1e3 * spec.marker_length:.2f} mm (record subtracts it); marker corner noise "
              f"{result.marker_corner_sigma:.3f} px (record's per-marker sigma)")
    if result.edge_sigma_scale is not None:
        print(f"marker corner errors {result.edge_sigma_scale:.2f} x their edge fits' sigma (edge_sigma_scale: record "
              f"gives each marker the corner sigma of its own image)")
    for warning in result.warnings:
        print(f"warning: {warning}")
    text = ("# camera intrinsics written by dbnimit calibrate (read by dbnimit record --intrinsics)\n"
            + yaml.safe_dump(result.to_yaml_dict(spec), sort_keys=False, default_flow_style=None))
    atomic_write_bytes(args.out, text.encode())
    ok, png = cv2.imencode(".png", coverage_image(result))
    if ok:
        atomic_write_bytes(coverage_path, png.tobytes())
    print(f"wrote {args.out} and {coverage_path}")
    return 0
