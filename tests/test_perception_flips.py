"""IPPE flips resolved over time (dbnimit.perception.flips) and in the tracker, on synthetic frames."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from dbnimit.perception.flips import consistent_branch, orientation_flips
from dbnimit.perception.tracking import TrackerSettings, track_poses

T = 60


def _frames(seed: int, flipped_share: float = 0.35, first_flipped: bool = True):
    """A slowly turning marker; its IPPE twin is the pose tilted 40° about a moving axis (smooth as well).
    In a share of the frames (and the first ones) the twin is the best solution and the truth the alternative."""
    rng = np.random.default_rng(seed)
    t = np.arange(T) * 0.2
    truth = Rotation.from_rotvec(np.outer(t, [0.02, 0.04, 0.08]))  # about 1° per frame
    twin = truth * Rotation.from_rotvec(np.outer(np.ones(T), [np.radians(40.0), 0.0, 0.0]))
    noise = lambda: Rotation.from_rotvec(rng.normal(0.0, np.radians(0.5), (T, 3)))  # noqa: E731
    seen_truth, seen_twin = (noise() * truth).as_quat(), (noise() * twin).as_quat()
    flipped = rng.random(T) < flipped_share
    if first_flipped:
        flipped[:3] = True
    best = np.where(flipped[:, None], seen_twin, seen_truth)
    alternative = np.where(flipped[:, None], seen_truth, seen_twin)
    position = np.outer(t, [0.01, 0.0, 0.0]) + [0.0, 0.0, 1.0]
    return t, truth.as_quat(), best, alternative, position, flipped


def _error_deg(quats, truth) -> np.ndarray:
    return np.degrees((Rotation.from_quat(quats).inv() * Rotation.from_quat(truth)).magnitude())


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_viterbi_picks_the_true_branch_in_every_frame(seed):
    t, truth, best, alt, _, flipped = _frames(seed)
    choice = consistent_branch(t, best, alt, sigma_rotation=np.radians(0.5))
    assert np.array_equal(choice, flipped)


def test_tracker_without_flips_and_the_per_frame_choice_locks_onto_the_wrong_branch():
    t, truth, best, alt, p, _ = _frames(3)
    nan = np.full_like(p, np.nan)
    args = (t, p, best, 0.002, np.radians(0.5))
    fixed = track_poses(*args, alternative_positions=p, alternative_quats=alt)
    greedy = track_poses(*args, settings=TrackerSettings(resolve_flips=False), alternative_positions=p,
                         alternative_quats=alt)
    raw = track_poses(*args, alternative_positions=nan, alternative_quats=np.full_like(best, np.nan))
    assert np.median(_error_deg(fixed.quat, truth)) < 1.0
    assert orientation_flips(fixed.quat, truth) == 0
    # the independent references: best-only measurements flip; the per-frame choice follows the first (flipped) frame
    assert orientation_flips(best, truth) > 5
    assert np.median(_error_deg(greedy.quat, truth)) > 20.0
    assert np.median(_error_deg(raw.quat, truth)) > 1.0


def test_gaps_and_missing_alternatives():
    t, truth, best, alt, _, flipped = _frames(4, first_flipped=False)
    best, alt = best.copy(), alt.copy()
    best[10:15] = np.nan                      # not seen
    keep = ~flipped.copy()
    keep[20:25] = True
    alt[20:25] = np.nan                       # no alternative (seen by two markers): must keep the best
    best[20:25] = np.where(flipped[20:25, None], alt[20:25], best[20:25])
    choice = consistent_branch(t, best, alt)
    assert not choice[10:15].any() and not choice[20:25].any()
    assert np.array_equal(choice[np.r_[0:10, 15:20, 25:T]], flipped[np.r_[0:10, 15:20, 25:T]])


def test_orientation_flips_counts_jumps_the_truth_does_not_make():
    truth = Rotation.from_rotvec(np.outer(np.linspace(0, 0.1, 10), [0, 0, 1])).as_quat()
    seen = truth.copy()
    seen[5] = (Rotation.from_quat(truth[5]) * Rotation.from_rotvec([0.5, 0, 0])).as_quat()
    assert orientation_flips(seen, truth) == 2          # into the flip and back out
    moving = Rotation.from_rotvec(np.outer(np.linspace(0, 3.0, 10), [0, 0, 1])).as_quat()
    assert orientation_flips(moving, moving) == 0


def test_multi_marker_consensus_outvotes_a_flipped_marker():
    """Three markers of one compound: the first one's best solution is the flipped twin; the others agree on the
    truth. The least-ambiguous-marker rule would follow the first; the consensus takes the truth for all three."""
    from dbnimit.perception.compounds import _consensus

    def pose(rotvec):
        T = np.eye(4)
        T[:3, :3] = Rotation.from_rotvec(rotvec).as_matrix()
        return T

    truth, twin = [0.1, 0.2, 0.3], [0.1 + np.radians(35.0), 0.2, 0.3]
    candidates = [[pose(twin), pose(truth)], [pose(truth), pose(twin)], [pose([0.1, 0.21, 0.3]), pose([0.7, 0.2, 0.3])]]
    chosen, alternative = _consensus(candidates)
    for T in chosen:
        assert np.degrees((Rotation.from_matrix(T[:3, :3]).inv() * Rotation.from_rotvec(truth)).magnitude()) < 1.0
    assert alternative is not None      # the twins agree with each other too: a runner-up branch exists
