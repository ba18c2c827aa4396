"""Recognition: the likelihood of a demonstration under learned skills, ranking, "none of these", baselines."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

import dbnimit as dbn
from dbnimit.demonstration import Demonstration, Trajectory
from dbnimit.errors import DataError
from dbnimit.recognition import calibrate, recognize, score, threshold_of
from dbnimit.recognition.baselines import HiddenMarkovModel, NearestNeighbour

T = 60


def _task():
    return dbn.Task.from_dict({
        "name": "shape", "robot": "point", "dim": 2, "objects": ["start", "end"],
        "relations": [{"object": "start", "reference": "initial"}, {"object": "end", "reference": "initial"}],
        "alignment": {"method": "none"}, "kernel": {"bandwidth": 0.03, "variance_floor": {"position": 1e-4}},
        "reproduction": {"method": "fusion", "steps": 50}})


def _shape(kind: str, rng: np.random.Generator, speed: float = 1.0) -> np.ndarray:
    s = np.clip(np.linspace(0, 1, T) ** speed, 0, 1)
    if kind == "line":
        x = np.stack([4 * s, 0.2 * s], axis=1)
    elif kind == "arc":
        x = np.stack([2 - 2 * np.cos(np.pi * s), 2 * np.sin(np.pi * s)], axis=1)
    else:   # "zigzag"
        x = np.stack([4 * s, np.abs(((4 * s) % 2) - 1) * 2 - 1], axis=1)
    return x + rng.normal(0, 0.05, x.shape) + rng.normal(0, 0.2, 2)


def _demo(x: np.ndarray, name: str) -> Demonstration:
    return Demonstration(np.linspace(0, 2, len(x)), effector=Trajectory(x),
                         objects={"start": Trajectory(x[0]), "end": Trajectory(x[-1])}, name=name)


def _demos(kind: str, n: int, seed: int) -> list[Demonstration]:
    rng = np.random.default_rng(seed)
    return [_demo(_shape(kind, rng, speed=rng.uniform(0.8, 1.25)), f"{kind}_{i}") for i in range(n)]


def _nll_along(demo, skill, path, weights, sigma_w=0.1):
    """Slope-weighted NLL and alignment cost along ``path``, per slice and dimension, by scipy.stats (independent
    of the scorer's arrays)."""
    from scipy.stats import norm

    x = demo.effector.position
    values = np.concatenate([x - demo.objects["start"].position[0], x - demo.objects["end"].position[0]], axis=1)
    mean = np.concatenate([r.position_mean for r in skill.relations], axis=1)
    std = np.sqrt(np.concatenate([r.position_var for r in skill.relations], axis=1))
    i, l = path[:, 0], path[:, 1]
    nll = -norm.logpdf(values[i], mean[l], std[l]).sum(axis=1)
    warp = 0.5 * ((demo.normalized_time()[i] - skill.time[l]) / sigma_w) ** 2
    norm_ = weights.sum() * values.shape[1]
    return float(weights @ nll) / norm_, float(weights @ warp) / norm_


def test_score_is_the_normalised_log_likelihood_along_the_best_warp():
    """The score's two parts equal the Gaussian NLL and the alignment cost along its path, recomputed with
    scipy.stats; and no other warp (the diagonal, a shifted one) costs less."""
    task = _task()
    skill = dbn.learn(task, _demos("arc", 6, 0))
    demo = _demos("arc", 1, 40)[0]
    result = score(demo, skill)
    path = result.path
    steps = np.diff(path, axis=0)
    weights = np.concatenate([[2.0], np.where(np.all(steps == 1, axis=1), 2.0, 1.0)])
    assert weights.sum() == demo.length + skill.steps          # slope weighting: every path weighs T + L
    fit, alignment = _nll_along(demo, skill, path, weights)
    assert result.fit == pytest.approx(fit, rel=1e-9)
    assert result.alignment == pytest.approx(alignment, rel=1e-9)
    assert result.score == pytest.approx(-(fit + alignment), rel=1e-12)
    # a linear warp from (0, 0) to (T-1, L-1): a valid path, never better than the optimum
    i = np.round(np.linspace(0, demo.length - 1, demo.length + skill.steps - 1)).astype(int)
    j = np.round(np.linspace(0, skill.steps - 1, demo.length + skill.steps - 1)).astype(int)
    linear = np.unique(np.stack([i, j], axis=1), axis=0)
    st = np.diff(linear, axis=0)
    assert np.all(st >= 0) and np.all(st.sum(axis=1) >= 1)
    w = np.concatenate([[2.0], np.where(np.all(st == 1, axis=1), 2.0, 1.0)])
    lin_fit, lin_align = _nll_along(demo, skill, linear, w)
    lin_total = (lin_fit + lin_align) * w.sum() / (demo.length + skill.steps)
    assert -result.score <= lin_total + 1e-12


def test_recognises_each_shape_from_skills_learned_without_it():
    task = _task()
    train = {k: _demos(k, 6, seed) for k, seed in (("line", 1), ("arc", 2), ("zigzag", 3))}
    skills = {k: dbn.learn(task, v) for k, v in train.items()}
    for kind, seed in (("line", 11), ("arc", 12), ("zigzag", 13)):
        for demo in _demos(kind, 3, seed):
            result = recognize(demo, skills)
            assert result.best == kind
            assert result.ranking[0].name == kind and result.margin > 0
            assert result.threshold is None


def test_public_api_exports_recognize():
    assert dbn.recognize is recognize


def test_none_of_these_for_a_shape_no_skill_knows():
    task = _task()
    skills = {}
    for kind, seed in (("line", 1), ("arc", 2)):
        demos = _demos(kind, 7, seed)
        skills[kind] = calibrate(dbn.learn(task, demos), task, demos)
        rec = skills[kind].recognition
        assert rec["statistic"] == "deviation" and rec["threshold"] >= max(rec["held_out_scores"])
    known = recognize(_demos("arc", 1, 22)[0], skills)
    assert known.best == "arc" and not known.none_of_these
    unknown = recognize(_demos("zigzag", 1, 23)[0], skills)
    assert unknown.none_of_these and unknown.best is None
    assert unknown.ranking[0].deviation > unknown.threshold


def test_threshold_survives_the_skill_file(tmp_path):
    task = _task()
    demos = _demos("line", 5, 4)
    skill = calibrate(dbn.learn(task, demos), task, demos)
    loaded = dbn.Skill.load(skill.save(tmp_path / "line.skill"))
    assert loaded.recognition == skill.recognition


def test_threshold_rule_is_the_log_normal_prediction_bound():
    """Against the prediction bound written out by hand, and its coverage on log-normal draws (independent of the
    rule's own arithmetic)."""
    from scipy.stats import t as student

    d = np.array([0.2, 0.3, 0.25, 0.4, 0.22, 1.1])
    x = np.log(d)
    expected = np.exp(x.mean() + student.ppf(0.95, 5) * x.std(ddof=1) * np.sqrt(1 + 1 / 6))
    assert threshold_of(d) == pytest.approx(expected, rel=1e-12)
    assert threshold_of(d, alpha=0.01) > threshold_of(d) > d.max() * 0.5
    rng = np.random.default_rng(0)
    draws = np.exp(rng.normal(-1.5, 0.6, (4000, 11)))          # 10 held-out deviations, then one new genuine one
    rejected = np.mean([row[-1] > threshold_of(row[:-1]) for row in draws])
    assert 0.04 < rejected < 0.06                             # α = 0.05 exactly for log-normal deviations
    for bad in ([0.3], [0.3, -0.1], [0.3, float("nan")]):
        with pytest.raises(DataError):
            threshold_of(bad)
    with pytest.raises(DataError, match="alpha"):
        threshold_of(d, alpha=0.7)


def test_deviation_is_the_score_without_the_entropy_term():
    task = _task()
    skill = dbn.learn(task, _demos("line", 6, 8))
    demo = _demos("line", 1, 9)[0]
    r = score(demo, skill)
    i, l = r.path[:, 0], r.path[:, 1]
    w = np.concatenate([[2.0], np.where(np.all(np.diff(r.path, axis=0) == 1, axis=1), 2.0, 1.0)])
    var = np.concatenate([rel.position_var for rel in skill.relations], axis=1)
    entropy = float(w @ (0.5 * np.log(2 * np.pi * var[l])).sum(axis=1)) / (w.sum() * var.shape[1])
    assert r.deviation > 0 and -r.score == pytest.approx(r.deviation + entropy, rel=1e-10)


def test_a_threshold_on_the_score_from_an_older_skill_file_still_applies():
    task = _task()
    skill = dbn.learn(task, _demos("line", 5, 4))
    demo = _demos("line", 1, 41)[0]
    s = score(demo, skill).score
    skill.recognition = {"threshold": s + 1.0, "held_out_scores": [s + 2.0], "statistic": "score"}
    assert recognize(demo, {"line": skill}).none_of_these
    skill.recognition = {"threshold": s - 1.0, "held_out_scores": [s], "statistic": "score"}
    assert recognize(demo, {"line": skill}).best == "line"


def test_bad_input_is_a_clear_error():
    task = _task()
    skill = dbn.learn(task, _demos("line", 4, 5))
    x = _shape("line", np.random.default_rng(0))
    no_objects = Demonstration(np.linspace(0, 2, T), effector=Trajectory(x), name="bare")
    with pytest.raises(DataError, match="bare: objects: expected 'start'"):
        score(no_objects, skill)
    with pytest.raises(DataError, match="no skill applies to this demonstration"):
        recognize(no_objects, {"line": skill})
    other = dbn.Task.from_dict({**_task().to_dict(), "objects": ["cup"], "relations": [{"object": "cup"}]})
    cup_demo = Demonstration(np.linspace(0, 2, T), effector=Trajectory(x), objects={"cup": Trajectory(x[-1])}, name="c")
    result = recognize(_demos("line", 1, 6)[0], {"line": skill, "cup": dbn.learn(other, [cup_demo, cup_demo])})
    assert result.best == "line" and [r.name for r in result.ranking] == ["line"]
    assert result.inapplicable == {"cup": "no object cup"} and "not applicable" in result.table()
    with pytest.raises(DataError, match="expected at least one skill"):
        recognize(_demos("line", 1, 6)[0], {})
    with pytest.raises(DataError, match="expected a dbnimit.Skill"):
        recognize(_demos("line", 1, 6)[0], {"x": "not a skill"})


def test_baselines_recognise_distinct_shapes():
    train = {k: _demos(k, 5, seed) for k, seed in (("line", 1), ("arc", 2), ("zigzag", 3))}
    demos = [d for v in train.values() for d in v]
    labels = [k for k, v in train.items() for _ in v]
    nn = NearestNeighbour(demos, labels)
    hmms = {k: HiddenMarkovModel.fit([d.effector.position for d in v], states=4, iterations=5) for k, v in train.items()}
    for kind, seed in (("line", 31), ("arc", 32), ("zigzag", 33)):
        demo = _demos(kind, 1, seed)[0]
        assert nn.classify(demo) == kind
        ll = {k: m.log_likelihood(demo.effector.position) for k, m in hmms.items()}
        assert max(ll, key=ll.get) == kind


def test_hmm_likelihood_matches_brute_force_enumeration():
    """Forward algorithm against the sum over every state sequence of a tiny HMM (independent computation)."""
    import itertools

    from scipy.stats import multivariate_normal

    rng = np.random.default_rng(0)
    model = HiddenMarkovModel(log_start=np.log([0.7, 0.3]), log_trans=np.log([[0.8, 0.2], [0.4, 0.6]]),
                              means=np.array([[0.0, 0.0], [1.0, 1.0]]), covs=np.stack([np.eye(2) * 0.5, np.eye(2)]))
    x = rng.normal(0.5, 1.0, (4, 2))
    start, trans = np.exp(model.log_start), np.exp(model.log_trans)
    total = 0.0
    for states in itertools.product(range(2), repeat=len(x)):
        p = start[states[0]]
        for t, k in enumerate(states):
            if t:
                p *= trans[states[t - 1], k]
            p *= multivariate_normal(model.means[k], model.covs[k]).pdf(x[t])
        total += p
    assert model.log_likelihood(x) == pytest.approx(np.log(total) / len(x), rel=1e-10)


def test_recognize_command(tmp_path, capsys):
    from dbnimit.cli import main

    task = _task()
    for kind, seed in (("line", 1), ("arc", 2)):
        demos = _demos(kind, 5, seed)
        calibrate(dbn.learn(task, demos), task, demos).save(tmp_path / f"{kind}.skill")
    skills = [str(tmp_path / "line.skill"), str(tmp_path / "arc.skill")]
    _demos("arc", 1, 50)[0].save(tmp_path / "new_arc.npz")
    assert main(["recognize", str(tmp_path / "new_arc.npz"), *skills, "--json", str(tmp_path / "r.json")]) == 0
    out = capsys.readouterr().out
    assert "-> arc" in out
    import json

    (row,) = json.loads((tmp_path / "r.json").read_text())
    assert row["best"] == "arc" and [r["skill"] for r in row["ranking"]] == ["arc", "line"]
    zig = tmp_path / "zig"
    zig.mkdir()
    _demos("zigzag", 1, 51)[0].save(zig / "z.npz")
    assert main(["recognize", str(zig), *skills]) == 1          # a folder; "none of these" is exit code 1
    assert "none of these" in capsys.readouterr().out
    assert main(["recognize", str(zig), str(tmp_path / "missing.skill")]) == 2


def _robot_demo(kind: str, i: int, rng: np.random.Generator) -> Demonstration:
    """A 3-D approach to a mug with orientation and joint angles: from above ("top") or from the side ("side")."""
    T = 50
    s = np.linspace(0, 1, T)[:, None]
    mug = np.array([0.5, 0.1 * i, 0.8]) + rng.normal(0, 0.02, 3)
    start = mug + (np.array([0.0, 0.0, 0.3]) if kind == "top" else np.array([-0.3, 0.0, 0.05]))
    x = start + s * (mug - start) + rng.normal(0, 0.003, (T, 3))
    axis = [0.0, np.pi, 0.0] if kind == "top" else [0.0, np.pi / 2, 0.0]
    rot = Rotation.from_rotvec(np.array(axis) + rng.normal(0, 0.03, (T, 3)))
    q = np.c_[np.pi - 0.02 + 0.3 * s[:, 0], (0.5 if kind == "top" else -0.5) * s[:, 0], 0.1 * s[:, 0]]
    q = (q + rng.normal(0, 0.01, q.shape) + np.pi) % (2 * np.pi) - np.pi
    return Demonstration(np.linspace(0, 2 + 0.2 * rng.random(), T), Trajectory(x, rot.as_quat()),
                         {"mug": Trajectory(mug, Rotation.from_rotvec(rng.normal(0, 0.1, 3)).as_quat())},
                         joints=q, name=f"{kind}_{i}")


def test_recognises_3d_pose_relations_with_joint_angles():
    """Object-frame pose relation (3-D rotation tangents) and joint constraints across ±π both enter the score."""
    task = dbn.Task.from_dict({"name": "grasp", "robot": "zora", "objects": ["mug"],
                               "relations": [{"object": "mug", "frame": "object", "dims": "pose"}],
                               "joint_constraints": "on", "alignment": {"method": "none"},
                               "reproduction": {"steps": 30}})
    rng = np.random.default_rng(3)
    skills = {k: dbn.learn(task, [_robot_demo(k, i, rng) for i in range(5)]) for k in ("top", "side")}
    for kind in ("top", "side"):
        for i in range(3):
            result = recognize(_robot_demo(kind, 10 + i, rng), skills)
            assert result.best == kind and result.margin > 1.0
            assert result.ranking[0].dims == 6 + 3                 # 3 position, 3 rotation, 3 joints per slice


@pytest.mark.slow
def test_bench_recognize_on_a_letter_format_folder(tmp_path, capsys):
    """The bench over any folder of letter-format files (one class per file): JSON keys, confusion matrix rows."""
    import json

    from dbnimit.cli import main

    for kind, seed in (("line", 1), ("arc", 2), ("zigzag", 3)):
        demos = _demos(kind, 4, seed)
        np.savez(tmp_path / f"{kind}.npz", t=np.linspace(0, 2, T), pos=np.stack([d.effector.position for d in demos]))
    assert main(["bench", "recognize", "--data", str(tmp_path), "--demos", "4", "--json", str(tmp_path / "r.json")]) == 0
    out = json.loads((tmp_path / "r.json").read_text())
    assert out["classes"] == ["arc", "line", "zigzag"] and out["folds"] == 12
    assert out["accuracy"] == 1.0 and np.trace(out["confusion"]) == 12
    assert all(sum(row) == 4 for row in out["dtw_confusion"] + out["hmm_confusion"])
    assert 0.0 <= out["false_none"] <= 1.0 and 0.0 <= out["true_none"] <= 1.0
    assert "DTW 1-NN" in capsys.readouterr().out
    assert main(["bench", "recognize", "--data", str(tmp_path), "--demos", "2"]) == 2


def test_learn_calibrate_command_stores_the_deviation_threshold(tmp_path, capsys):
    import yaml

    from dbnimit.cli import main

    (tmp_path / "shape.yaml").write_text(yaml.safe_dump(_task().to_dict()))
    (tmp_path / "demos").mkdir()
    demos = _demos("line", 5, 12)
    for d in demos:
        d.save(tmp_path / "demos" / f"{d.name}.npz")
    out = tmp_path / "line.skill"
    assert main(["learn", str(tmp_path / "shape.yaml"), str(tmp_path / "demos"), "-o", str(out), "--calibrate"]) == 0
    assert "recognition: deviation at most" in capsys.readouterr().out
    rec = dbn.Skill.load(out).recognition
    held = [score(d, dbn.learn(_task(), demos[:i] + demos[i + 1:])).deviation for i, d in enumerate(demos)]
    assert rec["statistic"] == "deviation" and rec["held_out_scores"] == pytest.approx(held, rel=1e-9)
    assert rec["threshold"] == pytest.approx(threshold_of(held), rel=1e-9)
