"""Camera calibration (dbnimit calibrate) on board images rendered by the test with known intrinsics, lens
distortion, sensor noise and ink spread; the refusals of degenerate view sets."""

from __future__ import annotations

import cv2
import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from dbnimit.cli import main
from dbnimit.perception.boards import BoardSpec
from dbnimit.perception.calibration import BoardView, CalibrationError, calibrate, detect_board_view
from dbnimit.perception.camera_model import CameraIntrinsics, load_camera
from dbnimit.perception.synthetic import render_board

TRUE = CameraIntrinsics(fx=372.0, fy=374.5, cx=243.0, cy=176.5, width=480, height=360,
                        dist=np.array([-0.18, 0.06, 0.0008, -0.0005, 0.0]))
SPEC = BoardSpec.from_dict({"type": "charuco", "squares": [7, 5], "square_length": 0.035, "marker_length": 0.026,
                            "dictionary": "DICT_4X4_50"})
SPREAD = 0.0004


def board_pose(rng: np.random.Generator, tilt: float = 0.6) -> np.ndarray:
    """camera_T_board: the board's centre 0.28-0.45 m ahead, off-axis, tilted up to ``tilt`` rad about x and y."""
    centre = np.array([0.5 * 7 * 0.035, 0.5 * 5 * 0.035, 0.0])
    R = Rotation.from_rotvec(np.r_[rng.uniform(-tilt, tilt, 2), rng.uniform(-0.3, 0.3)]).as_matrix()
    d = rng.uniform(0.28, 0.45)
    T = np.eye(4)
    T[:3, :3] = R
    T[:3, 3] = np.r_[rng.uniform(-0.3, 0.3, 2) * d, d] - R @ centre
    return T


@pytest.fixture(scope="module")
def photos():
    rng = np.random.default_rng(3)
    return [render_board(TRUE, board_pose(rng), SPEC, ink_spread=SPREAD, noise_std=1.5, rng=rng) for _ in range(9)]


def distortion_shift(a: CameraIntrinsics, b: CameraIntrinsics, pixels: np.ndarray | None = None) -> float:
    """px: the largest difference the two distortion models make to the same rays (through ``a``'s camera
    matrix, so the principal point's and focal length's own errors are not counted), at ``pixels`` (n, 2) of
    ``a`` or over a grid of the whole image."""
    if pixels is None:
        u, v = np.meshgrid(np.linspace(10, a.width - 10, 12), np.linspace(10, a.height - 10, 9))
        pixels = np.stack([u.ravel(), v.ravel()], 1)
    pixels = np.asarray(pixels, float).reshape(-1, 1, 2)
    rays = cv2.undistortPoints(pixels, a.K, a.dist).reshape(-1, 2)
    points = np.column_stack([rays, np.ones(len(rays))])
    back = cv2.projectPoints(points, np.zeros(3), np.zeros(3), a.K, b.dist)[0].reshape(-1, 2)
    return float(np.max(np.linalg.norm(back - pixels.reshape(-1, 2), axis=1)))


def test_calibration_recovers_the_rendered_intrinsics_and_ink_spread(photos):
    views = []
    for k, image in enumerate(photos):
        view, why = detect_board_view(image, SPEC, f"v{k}")
        views.append(view if view is not None else (f"v{k}", why))
    result = calibrate(views, (TRUE.width, TRUE.height), SPEC)
    got = result.intrinsics
    assert len(result.view_rms) >= 8
    for name in ("fx", "fy"):
        assert abs(getattr(got, name) / getattr(TRUE, name) - 1) < 0.005, (name, getattr(got, name))
    assert abs(got.cx - TRUE.cx) < 2.0 and abs(got.cy - TRUE.cy) < 2.0
    # 5 coefficients: the true mapping where corners were seen (k3 extrapolates wildly outside them)
    assert distortion_shift(TRUE, got, np.concatenate([v.image_points for v in result.views])) < 1.0
    assert result.rms < 0.3                                    # sharp renders with grey noise 1.5
    assert set(result.view_rms) <= {f"v{k}" for k in range(9)} and max(result.view_rms.values()) < 0.5
    # the markers appear 2 x 0.4 mm smaller than printed; the chessboard corners fix the pose regardless
    assert result.ink_spread == pytest.approx(SPREAD, abs=1.2e-4)
    assert all(s < 0.01 * got.fx for s in (result.std["fx"], result.std["fy"]))
    # the rendered lens has k3 = 0: with 4 coefficients the whole image is mapped right
    four = calibrate(views, (TRUE.width, TRUE.height), SPEC, distortion=4).intrinsics
    assert distortion_shift(TRUE, four) < 1.0


def test_no_ink_spread_is_measured_as_none():
    rng = np.random.default_rng(4)
    views = []
    for k in range(7):
        image = render_board(TRUE, board_pose(rng), SPEC, noise_std=1.0, rng=rng)
        views.append(detect_board_view(image, SPEC, f"v{k}")[0])
    result = calibrate([v for v in views if v is not None], (TRUE.width, TRUE.height), SPEC)
    assert abs(result.ink_spread) < 1e-4


def synthetic_views(poses, noise: float, rng) -> list[BoardView]:
    """Board views from projecting the corners through TRUE (no image), with pixel noise."""
    points = SPEC.corner_points()
    out = []
    for k, T in enumerate(poses):
        pix = cv2.projectPoints(points, cv2.Rodrigues(T[:3, :3])[0], T[:3, 3], TRUE.K, TRUE.dist)[0].reshape(-1, 2)
        out.append(BoardView(f"v{k}", points, pix + rng.normal(0, noise, pix.shape)))
    return out


def test_too_few_views_are_refused_with_the_reason():
    rng = np.random.default_rng(5)
    views = synthetic_views([board_pose(rng) for _ in range(3)], 0.1, rng) + [("blurry.png", "no marker found")]
    with pytest.raises(CalibrationError, match=r"usable in 3 views, expected at least 6.*blurry.png: no marker"):
        calibrate(views, (TRUE.width, TRUE.height), SPEC)


def test_views_all_facing_the_same_way_are_refused():
    """Boards parallel to the image plane in every view (Zhang's degenerate case): the focal length trades
    against the distance, so the calibration is refused rather than written."""
    rng = np.random.default_rng(6)
    poses = []
    for _ in range(8):
        T = board_pose(rng, tilt=0.0)
        T[:3, :3] = np.eye(3)
        poses.append(T)
    with pytest.raises(CalibrationError, match="faces the same way|focal length uncertain"):
        calibrate(synthetic_views(poses, 0.1, rng), (TRUE.width, TRUE.height), SPEC)


def test_calibrate_command_writes_the_yaml_record_reads(photos, tmp_path, capsys):
    folder = tmp_path / "photos"
    folder.mkdir()
    for k, image in enumerate(photos[:7]):
        cv2.imwrite(str(folder / f"p{k:02d}.png"), image)
    cv2.imwrite(str(folder / "p99_blank.png"), np.full((TRUE.height, TRUE.width), 200, np.uint8))
    out = tmp_path / "camera.yaml"
    code = main(["calibrate", str(folder), "--board", "charuco", "--squares", "7x5", "--square-length", "0.035",
                 "--marker-length", "0.026", "-o", str(out)])
    assert code == 0
    text = capsys.readouterr().out
    assert "reprojection RMS" in text and "skipped photos/p99_blank.png: no marker" in text
    assert "their edge fits' sigma (edge_sigma_scale" in text
    intrinsics, world_T_camera = load_camera(out)
    assert abs(intrinsics.fx / TRUE.fx - 1) < 0.01 and (intrinsics.width, intrinsics.height) == (480, 360)
    assert np.allclose(world_T_camera, np.eye(4))
    # the markers' corner errors in units of their own edge-fit σ: written, and read into record's noise model
    import yaml

    from dbnimit.perception.camera_model import load_corner_noise

    scale = yaml.safe_load(out.read_text())["edge_sigma_scale"]
    assert 0.1 < scale < 10 and load_corner_noise(out).edge_scale == scale
    coverage = cv2.imread(str(tmp_path / "camera_coverage.png"))
    assert coverage is not None and coverage.shape[:2] == (360, 480)
    # record reads the file: the board photos as stills of the board (the effector here), at the apparent size
    (tmp_path / "map.yaml").write_text("dictionary: DICT_4X4_50\neffector: board\ncompounds:\n  board:\n"
                                       "    board: {type: charuco, squares: [7, 5], square_length: 0.035, "
                                       "marker_length: 0.026}\n")
    code = main(["record", str(folder), "--intrinsics", str(out), "--markers", str(tmp_path / "map.yaml"),
                 "-o", str(tmp_path / "demos")])
    text = capsys.readouterr().out
    assert code == 0 and "stills: every frame estimated on its own" in text, text
    from dbnimit.demonstration import load_demonstrations

    demo = load_demonstrations(tmp_path / "demos")[0]
    assert demo.metadata["motion"] == "stills" and abs(demo.metadata["ink_spread"] - SPREAD) < 1.5e-4
    assert main(["calibrate", str(folder), "--board", "charuco", "--squares", "7", "--square-length", "0.035",
                 "--marker-length", "0.026", "-o", str(tmp_path / "b.yaml")]) == 2
    assert "--squares: expected COLSxROWS" in capsys.readouterr().err
