"""Issue 22's leftovers: a marker's corner σ measured from its own image (edge fits), the IPPE branch chosen by a
marker's neighbours on a shared compound, and ``record`` without an effector or from a single photo."""

from __future__ import annotations

import json

import cv2
import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from dbnimit.cli import main
from dbnimit.perception.boards import BoardSpec, board_compound
from dbnimit.perception.camera_model import CameraIntrinsics, CornerNoiseModel
from dbnimit.perception.flips import _swapped, choose_by_neighbours
from dbnimit.perception.marker_map import MarkerMap
from dbnimit.perception.markers import MarkerDetector
from dbnimit.perception.record import record_frames
from dbnimit.perception.synthetic import render_board

K = CameraIntrinsics(fx=600.0, fy=600.0, cx=319.5, cy=239.5, width=640, height=480)
BOARD = {"type": "charuco", "squares": [7, 5], "square_length": 0.04, "marker_length": 0.03}
SPEC = BoardSpec.from_dict(BOARD, default_dictionary="DICT_4X4_50")


def board_pose(rng: np.random.Generator, distance: float) -> np.ndarray:
    R = Rotation.from_rotvec(np.r_[rng.uniform(-0.5, 0.5, 2), rng.uniform(-0.4, 0.4)]).as_matrix()
    T = np.eye(4)
    T[:3, :3] = R
    T[:3, 3] = np.r_[0.0, 0.0, distance] - R @ np.array([0.14, 0.10, 0.0])
    return T


def test_edge_fit_sigma_keeps_far_markers_as_well_predicted_as_near_ones():
    """Board markers rendered at 0.45 m and at 1.1 m (grey noise 1.5; truth: the render's poses): with one corner σ
    for all (the one-number model) the far markers' median error / σ is over twice the near ones'; with each
    marker's corner σ from its own edge fits (fewer, rougher edge pixels far away) the two stay within 1.5x."""
    rng = np.random.default_rng(1)
    compound = board_compound("board", SPEC)
    detector = MarkerDetector("DICT_4X4_50", K, None, compound.marker_lengths)
    one_number, edge_fit = CornerNoiseModel(corner_sigma=1.0), CornerNoiseModel(corner_sigma=1.0, edge_scale=1.0)
    ratios = {"near": [], "far": []}
    for k in range(10):
        where = "near" if k % 2 else "far"
        truth = board_pose(rng, 0.45 if where == "near" else 1.1)
        for d in detector.detect(render_board(K, truth, SPEC, noise_std=1.5, rng=rng)):
            assert d.corner_sigma is None or 0 < d.corner_sigma < 1
            if d.corner_sigma is None:
                continue
            error = np.linalg.norm(d.camera_T_marker[:3, 3] - (truth @ compound.compound_T_markers[d.marker_id])[:3, 3])
            ratios[where].append([error / one_number.marker_sigmas(d.camera_T_marker, d.marker_length, d.cos_angle, K)[0],
                                  error / edge_fit.marker_sigmas(d.camera_T_marker, d.marker_length, d.cos_angle, K,
                                                                 d.corner_sigma)[0]])
    near, far = np.median(ratios["near"], axis=0), np.median(ratios["far"], axis=0)
    assert min(len(ratios["near"]), len(ratios["far"])) >= 40
    far_over_near = far / near
    assert far_over_near[0] > 2.0 and 0.67 < far_over_near[1] < 1.5, far_over_near
    # with calibrate's scale the corner σ is the measured one, else the one-number model
    model = CornerNoiseModel(corner_sigma=0.05, edge_scale=1.5)
    assert model.corner_px(1.0, 0.1) == pytest.approx(0.15)
    assert CornerNoiseModel(corner_sigma=0.05).corner_px(1.0, 0.1) == pytest.approx(0.05)


def test_neighbours_on_a_board_choose_each_markers_ippe_branch():
    """Every board marker's pose flipped to its other IPPE solution (where it has one): its neighbours' poses through
    the board's geometry take each back; a marker with no neighbour (a map of it alone) keeps the flip."""
    rng = np.random.default_rng(2)
    compound = board_compound("board", SPEC)
    detector = MarkerDetector("DICT_4X4_50", K, None, compound.marker_lengths)
    truth = board_pose(rng, 0.7)
    dets = detector.detect(render_board(K, truth, SPEC, noise_std=1.5, rng=rng))
    assert len(dets) >= 10

    def off_deg(d) -> float:
        T = truth @ compound.compound_T_markers[d.marker_id]
        return float(np.degrees((Rotation.from_matrix(d.camera_T_marker[:3, :3]).inv()
                                 * Rotation.from_matrix(T[:3, :3])).magnitude()))

    flipped_ids = [d.marker_id for d in dets if d.alternative_world_T_marker is not None and off_deg(_swapped(d)) > 10]
    assert len(flipped_ids) >= 3
    victims = set(flipped_ids[:3])              # three flipped among many: each is outvoted by the rest
    flipped = [_swapped(d) if d.marker_id in victims else d for d in dets]
    assert all(off_deg(d) > 10 for d in flipped if d.marker_id in victims)
    chosen = choose_by_neighbours(flipped, [compound])
    assert [d.marker_id for d in chosen] == [d.marker_id for d in dets]
    assert max(off_deg(d) for d in chosen) < 5.0
    alone = choose_by_neighbours([d for d in flipped if d.marker_id in victims][:1],
                                 [compound])                  # no neighbour seen: nothing to choose by
    assert off_deg(alone[0]) > 10


def test_record_without_an_effector_and_from_one_photo_writes_poses(tmp_path, capsys):
    """A board and one of its markers read alone, in one map without an effector: one run, one photo, every
    compound's pose in NAME.poses.json (no demonstration: it needs an effector and two frames)."""
    rng = np.random.default_rng(9)
    truth = board_pose(rng, 0.6)
    folder = tmp_path / "photo"
    folder.mkdir()
    cv2.imwrite(str(folder / "p0.png"), render_board(K, truth, SPEC, noise_std=1.5, rng=rng))
    (tmp_path / "camera.yaml").write_text(json.dumps(K.to_dict()))
    (tmp_path / "map.yaml").write_text(json.dumps({"dictionary": "DICT_4X4_50", "compounds": {
        "board": {"board": BOARD}, "m3": {"marker_length": 0.03, "markers": {"3": None}}}}))
    code = main(["record", str(folder), "--intrinsics", str(tmp_path / "camera.yaml"), "--markers",
                 str(tmp_path / "map.yaml"), "-o", str(tmp_path / "out")])
    text = capsys.readouterr().out
    assert code == 0 and "poses only: the marker map names no effector" in text, text
    assert not list((tmp_path / "out").glob("*.npz"))
    poses = json.loads((tmp_path / "out" / "photo.poses.json").read_text())
    assert poses["motion"] == "stills" and len(poses["frames"]) == 1
    bodies = poses["frames"][0]["bodies"]
    assert np.linalg.norm(np.array(bodies["board"]["position"]) - truth[:3, 3]) < 0.005
    m3 = truth @ board_compound("board", SPEC).compound_T_markers[3]
    assert np.linalg.norm(np.array(bodies["m3"]["position"]) - m3[:3, 3]) < 0.02
    assert bodies["board"]["sigma_position_m"] > 0 and 3 in bodies["board"]["markers"]
    # an effector and a single photo: poses only too, and said why
    marker_map = MarkerMap.from_dict({"dictionary": "DICT_4X4_50", "effector": "board",
                                      "compounds": {"board": {"board": BOARD}}}, "map.yaml")
    image = cv2.imread(str(folder / "p0.png"))
    rec = record_frames([(0.0, image, "p0")], K, marker_map)
    assert rec.demonstration is None and rec.poses()["frames"][0]["bodies"]["board"] is not None
    with pytest.raises(Exception, match="at least 1 frame"):
        record_frames([], K, marker_map)
