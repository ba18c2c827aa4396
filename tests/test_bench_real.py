"""``dbnimit bench real`` on synthetic pbdlib-format files (the shared data is not needed)."""

from __future__ import annotations

import json

import numpy as np
import pytest
from numpy.testing import assert_allclose

from dbnimit.bench import real
from dbnimit.cli import main
from dbnimit.errors import DataError
from dbnimit.pbdlib import load_reach_target


def _rot(a: float) -> np.ndarray:
    return np.array([[np.cos(a), -np.sin(a)], [np.sin(a), np.cos(a)]])


def write_reach_files(folder, n=9, steps=40):
    """Reaches from a common start to rotated targets, arriving along each target's second axis."""
    rng = np.random.default_rng(2)
    folder.mkdir(parents=True, exist_ok=True)
    for i in range(n):
        start = np.array([-10.0, -35.0]) + rng.normal(0, 0.5, 2)
        angle = np.pi / 16 * rng.integers(-5, 6)
        target = rng.uniform(-40, 40, 2) + [0.0, 40.0]
        R = _rot(angle)
        s = np.linspace(0, 1, steps)
        a = 0.5 - 0.5 * np.cos(np.pi * s)
        local_start = R.T @ (start - target)
        local = np.outer(1 - a, local_start) + np.outer(a * (1 - a), [0.0, -20.0]) + [1.0, 1.0] * a[:, None]
        x = target + local @ R.T + rng.normal(0, 0.3, (steps, 2))
        x[0] = start
        np.savez(folder / f"demo_{i:02d}.npz", t=np.arange(steps) * 0.05, x=x,
                 start_origin=start, start_rotation=np.eye(2), target_origin=target, target_rotation=R)


def write_letter_files(folder, demos=10):
    rng = np.random.default_rng(3)
    folder.mkdir(parents=True, exist_ok=True)
    t = np.linspace(0, 1, 200)
    base = np.stack([5 * np.sin(2 * np.pi * t), 8 * t - 4], axis=1)
    np.savez(folder / "A.npz", t=t, pos=base + rng.normal(0, 0.2, (demos, 1, 2)) + rng.normal(0, 0.05, (demos, 200, 2)))


@pytest.fixture
def data(tmp_path):
    write_reach_files(tmp_path / "reach_target")
    write_letter_files(tmp_path / "letters")
    return tmp_path


def test_errors_on_resampled_trajectories():
    a = np.stack([np.linspace(0, 1, 50), np.zeros(50)], axis=1)
    rmse, end = real.trajectory_errors(a + [0.0, 2.0], a[::7])  # every 7th of 50 samples keeps both ends
    assert rmse == pytest.approx(2.0) and end == pytest.approx(2.0)


def test_reach_json_keeps_its_format_and_both_methods_run(data, tmp_path):
    out = {}
    for method in ("fusion", "batch"):
        path = tmp_path / f"{method}.json"
        assert main(["bench", "real", "--data", str(data), "--kind", "reach", "--method", method, "--mix", "off",
                     "--json", str(path)]) == 0
        out[method] = json.loads(path.read_text())
        rows = out[method]["per_demo"]
        assert [r["name"] for r in rows] == [f"demo_{i:02d}" for i in range(9)]
        assert out[method]["rmse_mean"] == pytest.approx(np.mean([r["rmse"] for r in rows]))
        assert out[method]["endpoint_mean"] == pytest.approx(np.mean([r["endpoint"] for r in rows]))
        assert out[method]["method"] == method
        assert out[method]["regression"] == "ll" and out[method]["covariance"] == "joint"  # the shipped task
    # both follow the synthetic reaches (paths of 60-100 units) within a fraction of their length, differently
    demos = load_reach_target(data / "reach_target")
    length = np.mean([np.sum(np.linalg.norm(np.diff(d.effector.position, axis=0), axis=1)) for d in demos])
    for method in out:
        assert out[method]["rmse_mean"] < 0.15 * length
    assert out["fusion"]["rmse_mean"] != out["batch"]["rmse_mean"]


def test_batch_smoothness_sigma_is_the_demos_rms_velocity(data):
    demos = load_reach_target(data / "reach_target")
    v = np.concatenate([np.diff(d.effector.position, axis=0) / 0.05 for d in demos])
    assert real.velocity_sigma_of(demos) == pytest.approx(np.sqrt(np.mean(v**2)))


def test_inner_cross_validation_picks_the_best_candidate_from_training_demos_only(data):
    demos = load_reach_target(data / "reach_target")
    task = real.shipped_task("reach")
    chosen, scores = real.select_kernel(task, demos[1:], bandwidths=(0.02, 0.3), shrinkages=(0.0, 0.5))
    assert set(scores) == {(0.02, 0.0), (0.02, 0.5), (0.3, 0.0), (0.3, 0.5)}
    best = min(scores, key=scores.get)
    assert (chosen.kernel.bandwidth, chosen.kernel.shrinkage) == best
    # the score is the mean inner leave-one-out RMSE of that candidate
    inner = real.with_kernel(task, *best)
    expected = np.mean([real.fold_errors(inner, [d for j, d in enumerate(demos[1:]) if j != i], d, None, "fusion")[0]
                        for i, d in enumerate(demos[1:])])
    assert scores[best] == pytest.approx(expected)
    rows = real.leave_one_out(task, demos, bandwidth_grid=(0.02, 0.3))
    assert all(r["bandwidth"] in (0.02, 0.3) for r in rows)


def test_letters_and_option_errors(data, tmp_path):
    path = tmp_path / "letters.json"
    # the methods themselves (--mix off: not the blended mean where an inner leave-one-out prefers it)
    assert main(["bench", "real", "--data", str(data), "--kind", "letters", "--method", "fusion", "--mix", "off",
                 "--json", str(path)]) == 0
    out = json.loads(path.read_text())
    assert [r["name"] for r in out["per_demo"]] == ["A"] and out["regression"] == "nw"
    # the end point is given, but Nadaraya-Watson is biased at t = 1 on this fast stroke; local-linear is not
    assert out["endpoint_mean"] > 0.1
    assert main(["bench", "real", "--data", str(data), "--kind", "letters", "--method", "fusion", "--regression", "ll",
                 "--mix", "off", "--json", str(path)]) == 0
    assert json.loads(path.read_text())["endpoint_mean"] < 0.25 * out["endpoint_mean"]
    assert main(["bench", "real", "--data", str(data), "--shrinkage", "cv", "--covariance", "diagonal"]) == 2
    assert main(["bench", "real", "--data", str(data), "--bandwidth", "-1"]) == 2
    assert main(["bench", "real", "--data", str(tmp_path / "nowhere")]) == 2


def test_ridge_cv_of_the_trajectory_method_scores_its_own_map(data):
    """--ridge cv with --method trajectory: each λ scored by the trajectory MAP's inner leave-one-out (the conditioned
    mean prefers larger λ than the MAP does), computed here fold by fold."""
    from dbnimit.pbdlib import load_reach_target

    demos = load_reach_target(data / "reach_target")
    task = real.shipped_task("reach")
    train = demos[1:]
    best, scores = real.select_ridge(task, train, grid=(1.0, float("inf")), method="trajectory")
    for lam in (1.0, float("inf")):
        expected = np.mean([real.fold_errors(task, [d for j, d in enumerate(train) if j != i], d, None, "trajectory", lam)[0]
                            for i, d in enumerate(train)])
        assert scores[lam] == pytest.approx(expected)
    assert best == min(scores, key=scores.get)
    _, conditioned = real.select_ridge(task, train, grid=(1.0, float("inf")))
    assert conditioned != scores


def test_with_kernel_changes_only_what_is_asked():
    task = real.shipped_task("reach")
    changed = real.with_kernel(task, bandwidth=0.02)
    assert changed.kernel.bandwidth == 0.02 and changed.kernel.shrinkage == task.kernel.shrinkage
    assert changed.relations == task.relations
    assert_allclose(real.with_kernel(task, shrinkage=0.3).kernel.shrinkage, 0.3)


def test_letter_demos_last_runs_over_the_last_ten_of_letters_that_have_more(tmp_path):
    """--letter-demos last: the folds hold out each of a letter's last 10 demos (so the baseline differs from the
    first 10's); a letter with only 10 is left out, and a folder with none is a ConfigError (exit 2)."""
    write_letter_files(tmp_path / "letters", demos=13)
    rows = {}
    for which in ("first", "last"):
        path = tmp_path / f"{which}.json"
        assert main(["bench", "real", "--data", str(tmp_path), "--kind", "letters", "--method", "fusion",
                     "--letter-demos", which, "--workers", "1", "--json", str(path)]) == 0
        rows[which] = json.loads(path.read_text())
    assert rows["last"]["letter_demos"] == "last" and [r["name"] for r in rows["last"]["per_demo"]] == ["A"]
    assert rows["last"]["baseline_rmse_mean"] != rows["first"]["baseline_rmse_mean"]
    write_letter_files(tmp_path / "ten" / "letters", demos=10)
    assert main(["bench", "real", "--data", str(tmp_path / "ten"), "--kind", "letters", "--letter-demos", "last"]) == 2
    assert main(["bench", "real", "--data", str(tmp_path), "--kind", "reach", "--letter-demos", "last"]) == 2


def test_mix_takes_per_fold_what_the_inner_leave_one_out_prefers(data):
    """``--mix cv``: each fold reproduces with the method or the blended mean, whichever scored lower when each of the
    fold's training demos was reproduced from the others (checked here from the inner folds themselves)."""
    from dbnimit.learning.baseline_mix import choose_mix, mixed_path, path_rmse

    demos = load_reach_target(data / "reach_target")[:5]
    task = real.shipped_task("reach")
    train, held = demos[1:], demos[0]
    weight, scores = real.select_mix(task, train, None, "fusion")
    inner = [([d for j, d in enumerate(train) if j != i], d) for i, d in enumerate(train)]
    method = np.mean([real.fold_errors(task, rest, d, None, "fusion")[0] for rest, d in inner])
    blended = np.mean([real.trajectory_errors(real.blended_mean(task, rest, d), d.effector.position)[0]
                       for rest, d in inner])
    assert scores == pytest.approx({1.0: method, 0.0: blended})
    assert weight == (1.0 if method <= blended else 0.0)
    row = real.fold_row(task, demos, 0, method="fusion", mix="cv")
    assert row["mix"] == weight
    expected = real.fold_errors(task, train, held, None, "fusion")[0] if weight == 1.0 else row["baseline_rmse"]
    assert row["rmse"] == pytest.approx(expected)
    # the mix itself: w = 0.5 lies half-way; a weight outside [0, 1] is refused
    a, b = np.zeros((10, 2)), np.ones((30, 2))
    np.testing.assert_allclose(mixed_path(a, b, 0.5, n=7), np.full((7, 2), 0.5))
    assert path_rmse(a, b) == pytest.approx(np.sqrt(2.0))
    assert choose_mix([a], [b], [b])[0] == 0.0 and choose_mix([a], [b], [a])[0] == 1.0
    with pytest.raises(DataError, match="weight: expected a fraction"):
        mixed_path(a, b, 1.5)
