"""The trajectory-level model (dbnimit.learning.trajectory) and its factor (factors/trajectory_prior.py)."""

from __future__ import annotations

import numpy as np
import pytest
from numpy.testing import assert_allclose

from dbnimit import Demonstration, Scene, Task
from dbnimit.demonstration import Trajectory
from dbnimit.errors import ConfigError
from dbnimit.fusion import fuse
from dbnimit.inference.adapter import from_skill
from dbnimit.inference.batch import BatchSolver
from dbnimit.learning import Skill, learn
from dbnimit.factors.trajectory_prior import Params
from dbnimit.inference.adapter import trajectory_settings
from dbnimit.learning.trajectory import fit_trajectory, markov_chain, scene_frames

L = 30


def _task(relations: list[dict]) -> Task:
    objects = sorted({r["object"] for r in relations})
    return Task.from_dict({"name": "synthetic", "robot": "point", "dim": 2, "objects": objects, "relations": relations,
                           "alignment": {"method": "none"}, "kernel": {"bandwidth": 0.005,
                                                                     "variance_floor": {"position": 1e-6}},
                           "reproduction": {"method": "fusion", "steps": L}})


def _scene(demo: Demonstration) -> Scene:
    return Scene(objects={k: {"position": v.position[0]} for k, v in demo.objects.items()},
                 start_effector=demo.effector.position[0])


def test_recovers_a_known_cross_time_covariance():
    """Residuals drawn from a known rank-2 covariance over all slices: the model's low-rank factor finds it."""
    rng = np.random.default_rng(0)
    s = np.linspace(0, 1, L)
    mean = np.stack([np.sin(np.pi * s), s], axis=1)
    U = np.stack([np.concatenate([np.sin(np.pi * s), 0.5 * s]), np.concatenate([0.3 * np.cos(np.pi * s), s * s])], axis=1)
    demos = []
    for n in range(600):
        x = mean + (U @ rng.normal(size=2)).reshape(2, L).T
        demos.append(Demonstration(s, effector=Trajectory(x), objects={"origin": Trajectory(np.zeros(2))}, name=f"d{n}"))
    task = _task([{"object": "origin", "reference": "initial"}])
    skill = learn(task, demos)
    model = fit_trajectory(skill, demos, rank=2)
    # the model's vector is (slice, axis)-major; U above is (axis, slice)-major
    truth = U.reshape(2, L, 2).transpose(1, 0, 2).reshape(2 * L, 2)
    learned = model.basis @ model.basis.T
    err = np.linalg.norm(learned - truth @ truth.T) / np.linalg.norm(truth @ truth.T)
    assert err < 0.12
    # a rank-1 fit misses the second direction: the test could fail
    one = fit_trajectory(skill, demos, rank=1).basis
    assert np.linalg.norm(one @ one.T - truth @ truth.T) / np.linalg.norm(truth @ truth.T) > 0.05


def _letter_demos(n: int, seed: int) -> list[Demonstration]:
    """Strokes whose bulge grows with the start-to-end displacement (a cross-time covariance with the end)."""
    rng = np.random.default_rng(seed)
    s = np.linspace(0, 1, L)
    demos = []
    for i in range(n):
        start = rng.normal(0, 1.0, 2)
        disp = np.array([6.0, 0.0]) + rng.normal(0, 1.5, 2)
        bulge = 0.8 * disp[0]
        x = start + np.outer(s, disp) + np.outer(np.sin(np.pi * s), [0.0, bulge]) + rng.normal(0, 0.05, (L, 2))
        x[0], x[-1] = start, start + disp
        demos.append(Demonstration(s, effector=Trajectory(x), objects={"start": Trajectory(x[0]), "end": Trajectory(x[-1])},
                                   name=f"d{i}"))
    return demos


@pytest.mark.parametrize("ridge", [0.0, 0.3, np.inf])
def test_conditioning_matches_the_closed_form(ridge):
    """The conditioned mean = fused base + μ_g + Σ_gz (Σ_zz + λ I)⁻¹ (z − μ_z), computed plainly from sample moments."""
    demos = _letter_demos(12, 1)
    task = _task([{"object": "start", "reference": "initial"}, {"object": "end", "reference": "initial"}])
    skill = learn(task, demos)
    model = fit_trajectory(skill, demos, ridge=ridge)
    # independent: the residuals to fusion.fuse, the features = end − start, moments by np.cov
    G = np.stack([(d.effector.position - fuse(skill, _scene(d)).mean).reshape(-1) for d in demos])
    Z = np.stack([d.objects["end"].position[0] - d.objects["start"].position[0] for d in demos])
    Zs = (Z - Z.mean(0)) / Z.std(0)
    joint = np.cov(np.concatenate([G, Zs], axis=1).T, bias=True)
    P = G.shape[1]
    Sgz, Szz = joint[:P, P:], joint[P:, P:]
    new = _letter_demos(1, 7)[0]
    z = (new.objects["end"].position[0] - new.objects["start"].position[0] - Z.mean(0)) / Z.std(0)
    correction = G.mean(0) if np.isinf(ridge) else G.mean(0) + Sgz @ np.linalg.solve(Szz + ridge * np.eye(2), z)
    expected = fuse(skill, _scene(new)).mean + correction.reshape(L, 2)
    got, cov = model.condition(*scene_frames(skill.relations, _scene(new), skill.seconds, skill.duration))
    assert_allclose(got, expected, atol=1e-8)
    assert cov.shape == (2 * L, 2 * L) and np.all(np.linalg.eigvalsh(cov) > 0)


def test_conditioning_on_the_displacement_helps_where_the_path_depends_on_it():
    demos = _letter_demos(10, 2)
    task = _task([{"object": "start", "reference": "initial"}, {"object": "end", "reference": "initial"}])
    errors = {0.01: [], np.inf: []}
    for new in _letter_demos(20, 3):
        skill = learn(task, demos)
        frames = scene_frames(skill.relations, _scene(new), skill.seconds, skill.duration)
        for model in fit_trajectory(skill, demos, ridge=list(errors)):
            errors[model.ridge].append(np.sqrt(np.mean((model.condition(*frames)[0] - new.effector.position) ** 2)))
    assert np.mean(errors[0.01]) < 0.5 * np.mean(errors[np.inf])


def _rot(a: float) -> np.ndarray:
    return np.array([[np.cos(a), -np.sin(a)], [np.sin(a), np.cos(a)]])


def _reach_demos(n: int, seed: int) -> list[Demonstration]:
    """Reaches from a start frame to a rotated target frame whose final offset, in the target's frame, grows with
    where the start lies as the target sees it (linear there, not in world coordinates)."""
    rng = np.random.default_rng(seed)
    s = np.linspace(0, 1, L)
    demos = []
    for i in range(n):
        start, a_s = rng.normal(0, 1.0, 2), rng.uniform(-0.3, 0.3)
        target, a_t = np.array([8.0, 0.0]) + rng.normal(0, 2.0, 2), rng.uniform(-1.2, 1.2)
        seen = _rot(a_t).T @ (start - target)
        end = target + _rot(a_t) @ (np.array([0.0, -1.0]) + 0.2 * seen)
        x = start + np.outer(3 * s ** 2 - 2 * s ** 3, end - start) + rng.normal(0, 0.02, (L, 2))
        x[0] = start
        objects = {"start": Trajectory(start, orientation=a_s), "target": Trajectory(target, orientation=a_t)}
        demos.append(Demonstration(s, effector=Trajectory(x), objects=objects, name=f"r{i}"))
    return demos


def _reach_task() -> Task:
    return _task([{"object": "start", "reference": "initial", "frame": "object"},
                  {"object": "target", "reference": "initial", "frame": "object"}])


def _frame_scene(demo: Demonstration) -> Scene:
    return Scene(objects={k: {"position": v.position[0], "orientation": v.orientation[0]} for k, v in demo.objects.items()},
                 start_effector=demo.effector.position[0])


def test_object_frames_each_regress_in_their_own_frame_and_fuse_by_the_gls_weights():
    """Two object-frame relations: each frame's correction = μ_k + Σ_gz,k (Σ_zz,k + λ I)⁻¹ z̃_k from sample moments of
    the residual and the other frame's pose *in frame k*; the path is the GLS of the relations with their means shifted
    by these corrections (written out here: Λ = Σ_k R_k Σ_k⁻¹ R_kᵀ with the diagonal per-slice variances)."""
    demos = _reach_demos(14, 3)
    skill = learn(_reach_task(), demos)
    ridge = 0.2
    model = fit_trajectory(skill, demos, ridge=ridge)

    def frames_of(demo):
        poses = [demo.objects[r.object] for r in skill.relations]
        return [p.position[0] for p in poses], [p.rotation_matrices()[0] for p in poses]

    def seen(k, p, R):
        j = 1 - k
        Rk = R[k].T @ R[j]
        return np.r_[R[k].T @ (p[j] - p[k]), Rk[0, 0], Rk[1, 0]]

    base = [fuse(skill, _frame_scene(d)).mean for d in demos]
    new = _reach_demos(1, 11)[0]
    p_new, R_new = frames_of(new)
    corrections = []
    for k in range(2):
        G = np.stack([((d.effector.position - b) @ frames_of(d)[1][k]).reshape(-1) for d, b in zip(demos, base)])
        Z = np.stack([seen(k, *frames_of(d)) for d in demos])
        Zs = (Z - Z.mean(0)) / Z.std(0)
        joint = np.cov(np.concatenate([G, Zs], axis=1).T, bias=True)
        P = G.shape[1]
        z = (seen(k, p_new, R_new) - Z.mean(0)) / Z.std(0)
        corrections.append((G.mean(0) + joint[:P, P:] @ np.linalg.solve(joint[P:, P:] + ridge * np.eye(4), z)).reshape(L, 2))
    var = [r.position_var for r in skill.relations]
    expected = []
    for t in range(L):
        info = sum(R_new[k] @ np.diag(1 / var[k][t]) @ R_new[k].T for k in range(2))
        vec = sum(R_new[k] @ np.diag(1 / var[k][t]) @ (R_new[k].T @ p_new[k] + skill.relations[k].position_mean[t]
                                                        + corrections[k][t]) for k in range(2))
        expected.append(np.linalg.solve(info, vec))
    got, _ = model.condition(*scene_frames(skill.relations, _frame_scene(new), skill.seconds, skill.duration))
    assert_allclose(got, np.array(expected), atol=1e-8)


def test_the_target_frame_predicts_where_a_reach_ends():
    """The final offset is linear in the start as the target frame sees it: the model predicts the end far better than
    the per-slice model plus the mean residual (λ = ∞), which can only place the average offset."""
    demos = _reach_demos(12, 4)
    skill = learn(_reach_task(), demos)
    fitted, plain = fit_trajectory(skill, demos, ridge=[0.01, np.inf])
    errors = {0.01: [], np.inf: []}
    for new in _reach_demos(20, 5):
        frames = scene_frames(skill.relations, _frame_scene(new), skill.seconds, skill.duration)
        for model in (fitted, plain):
            errors[model.ridge].append(np.linalg.norm(model.condition(*frames)[0][-1] - new.effector.position[-1]))
    assert np.mean(errors[0.01]) < 0.25 * np.mean(errors[np.inf])


def test_markov_chain_keeps_slice_and_pair_marginals():
    rng = np.random.default_rng(4)
    n, d = 6, 2
    A = rng.normal(size=(n * d, n * d))
    cov = A @ A.T + 0.1 * np.eye(n * d)
    mean = rng.normal(size=(n, d))
    W0, gains, whites = markov_chain(mean, cov)
    # the chain's rows r = J x − c; its Gaussian has covariance (JᵀJ)⁻¹ and mean J⁺ c
    J = np.zeros((n * d, n * d))
    J[:d, :d] = W0
    for t in range(n - 1):
        rows = slice((t + 1) * d, (t + 2) * d)
        J[rows, t * d:(t + 1) * d] = -whites[t] @ gains[t]
        J[rows, (t + 1) * d:(t + 2) * d] = whites[t]
    chain = np.linalg.inv(J.T @ J)
    for t in range(n):
        b = slice(t * d, (t + 1) * d)
        assert_allclose(chain[b, b], cov[b, b], atol=1e-9)
        if t < n - 1:
            c = slice((t + 1) * d, (t + 2) * d)
            assert_allclose(chain[b, c], cov[b, c], atol=1e-9)
    # far blocks differ (the chain is an approximation): the test would see a full-Gaussian factor
    assert np.abs(chain[:d, -d:] - cov[:d, -d:]).max() > 1e-3


def test_factor_map_is_the_conditioned_mean_and_the_skill_file_keeps_the_model(tmp_path):
    demos = _letter_demos(10, 5)
    task = _task([{"object": "start", "reference": "initial"}, {"object": "end", "reference": "initial"}])
    skill = learn(task, demos, trajectory={"ridge": 0.1})
    path = skill.save(tmp_path / "s.skill")
    loaded = Skill.load(path)
    new = _letter_demos(1, 9)[0]
    frames = scene_frames(skill.relations, _scene(new), skill.seconds, skill.duration)
    mean, _ = skill.trajectory.condition(*frames)
    assert_allclose(loaded.trajectory.condition(*frames)[0], mean, atol=1e-12)
    # start where the model expects it: the chain alone (with the start prior) has its optimum at the mean
    scene = Scene(objects={k: {"position": v.position[0]} for k, v in new.objects.items()}, start_effector=mean[0])
    settings = trajectory_settings(loaded, {"factors": ["observation", "trajectory_prior"], "start_ramp": 0.0})
    problem = from_skill(loaded, scene, settings=settings)
    Q = BatchSolver().solve(problem).q
    assert_allclose(Q, mean, atol=1e-4)
    # from another start the MAP bends towards it and then follows the model (conditioning through the chain)
    shifted = Scene(objects=scene.objects, start_effector=mean[0] + [0.5, 0.0])
    Q2 = BatchSolver().solve(from_skill(loaded, shifted, settings=settings)).q
    assert np.linalg.norm(Q2[0] - mean[0] - [0.5, 0.0]) < 1e-2 and np.linalg.norm(Q2[-1] - mean[-1]) < 0.2


def test_a_far_start_joins_the_chain_over_the_start_ramp():
    """The start model of the inference applied to the chain (factors.trajectory_prior.join_from_start): a start the
    chain's slice-0 Gaussian holds leaves the chain as learned; a far one shifts the mean by (1 − w)(start − m_0) and
    weights the rows by √w, so the MAP starts there and is the conditioned mean once the ramp is over."""
    from dbnimit.factors.trajectory_prior import chain_rows, join_from_start
    from dbnimit.inference.start_model import start_weights

    demos = _letter_demos(10, 5)
    task = _task([{"object": "start", "reference": "initial"}, {"object": "end", "reference": "initial"}])
    skill = learn(task, demos, trajectory={"ridge": 0.1})
    new = _letter_demos(1, 9)[0]
    frames = scene_frames(skill.relations, _scene(new), skill.seconds, skill.duration)
    mean, _ = skill.trajectory.condition(*frames)
    ramp = 0.4 * skill.duration
    settings = trajectory_settings(skill, {"factors": ["observation", "trajectory_prior"], "start_ramp": ramp})
    objects = {k: {"position": v.position[0]} for k, v in new.objects.items()}
    near = from_skill(skill, Scene(objects=objects, start_effector=mean[0]), settings=settings)
    m, W0, _, _, _ = chain_rows(skill.trajectory, near)
    same, weight = join_from_start(near, m, W0)
    assert np.array_equal(same, m) and np.all(weight == 1.0)
    start = mean[0] + [0.5, 0.0]
    far = from_skill(skill, Scene(objects=objects, start_effector=start), settings=settings)
    shifted, weight = join_from_start(far, m, W0)
    w = start_weights(far.t, ramp)
    assert_allclose(weight, np.sqrt(w)) and weight[0] == 0.0
    assert_allclose(shifted - m, (1.0 - w)[:, None] * (start - m[0]), atol=1e-12)
    Q = BatchSolver().solve(far).q
    after = far.t >= far.t[0] + ramp
    assert np.linalg.norm(Q[0] - start) < 1e-3
    assert np.abs(Q[after] - mean[after]).max() < 1e-3


def test_factor_without_a_model_is_a_config_error():
    demos = _letter_demos(5, 6)
    task = _task([{"object": "start", "reference": "initial"}, {"object": "end", "reference": "initial"}])
    skill = learn(task, demos)
    with pytest.raises(ConfigError, match="trajectory"):
        from_skill(skill, _scene(demos[0]), settings={"factors": ["observation", "trajectory_prior"]})


def _arm_model(steps: int):
    """A 3-D trajectory model over relations 'mug' and 'target' (the objects of straight_skill_problem)."""
    rng = np.random.default_rng(8)
    s = np.linspace(0, 1, steps)
    demos = []
    for i in range(8):
        mug, target = np.r_[0.4, 0.2, 0.3] + rng.normal(0, 0.02, 3), np.r_[0.4, -0.2, 0.3] + rng.normal(0, 0.02, 3)
        x = np.outer(1 - s, mug) + np.outer(s, target) + np.outer(np.sin(np.pi * s), [0, 0, 0.1]) + rng.normal(0, 0.003, (steps, 3))
        demos.append(Demonstration(s, effector=Trajectory(x), objects={"mug": Trajectory(mug), "target": Trajectory(target)},
                                   name=f"arm{i}"))
    task = Task.from_dict({"name": "arm", "robot": "point", "dim": 3, "objects": ["mug", "target"],
                           "relations": [{"object": "mug", "reference": "initial"}, {"object": "target", "reference": "initial"}],
                           "alignment": {"method": "none"}, "kernel": {"bandwidth": 0.05},
                           "reproduction": {"method": "fusion", "steps": steps}})
    return learn(task, demos, trajectory=True).trajectory


def test_on_a_robot_the_jacobians_match_central_differences_and_a_solve_follows_the_model():
    from dbnimit.inference.kinematics import ChainKinematics
    from dbnimit.inference.settings import DEFAULT_FACTORS, InferenceSettings
    from dbnimit.inference.testing import ToyArm, numeric_pair_jacobians, numeric_slice_jacobian, straight_skill_problem

    steps = 12
    model = _arm_model(steps)
    arm = ChainKinematics(ToyArm())
    # start_ramp 0: the chain as learned, whatever the start (the start join has its own test above)
    only = straight_skill_problem(arm, L=steps, settings=InferenceSettings(factors=("trajectory_prior",), start_ramp=0.0,
                                                                          factor_params={"trajectory_prior": Params(model=model)}))
    rng = np.random.default_rng(1)
    Q = rng.uniform(-1.0, 1.0, (steps, arm.n))
    r, J = only.slice_residuals(Q)[:2]
    assert_allclose(J, numeric_slice_jacobian(only, Q), atol=1e-5)
    assert np.all(r[1:] == 0.0) and np.abs(r[0]).max() > 0
    _, Ja, Jb = only.pair_residuals(Q[:-1], Q[1:])
    num_a, num_b = numeric_pair_jacobians(only, Q[:-1], Q[1:])
    assert_allclose(Ja, num_a, atol=1e-5)
    assert_allclose(Jb, num_b, atol=1e-5)
    # with the start prior, the solve's effector path is the chain conditioned on the start: x̂_{t+1} = m_{t+1} + A_t (x̂_t − m_t)
    from dbnimit.factors.trajectory_prior import chain_rows

    problem = straight_skill_problem(arm, L=steps, settings=InferenceSettings(
        factors=("observation", "trajectory_prior"), start_ramp=0.0, factor_params={"trajectory_prior": Params(model=model)}))
    m, _, A, _, _ = chain_rows(model, problem)
    path = arm.evaluate(BatchSolver().solve(problem).q).p
    expected = [path[0]]
    for t in range(steps - 1):
        expected.append(m[t + 1] + A[t] @ (expected[-1] - m[t]))
    assert_allclose(path, np.array(expected), atol=2e-3)
    assert np.abs(path - m).max() > 0.05      # the start is far from the model's: conditioning moved the path


def test_bench_baseline_is_the_blended_mean_and_rows_carry_it():
    from dbnimit.bench import real

    demos = _letter_demos(6, 11)
    task = real.shipped_task("letters")
    train, held = demos[1:], demos[0]
    m = np.mean([d.effector.position for d in train], axis=0)     # all on the same L-point axis already
    s = np.linspace(0, 1, L)[:, None]
    plain = m + (1 - s) * (held.effector.position[0] - m[0]) + s * (held.effector.position[-1] - m[-1])
    assert_allclose(real.blended_mean(task, train, held, steps=L), plain, atol=1e-12)
    rows = real.leave_one_out(real.with_kernel(task, 0.05), demos[:4], method="conditioned", ridge="cv")
    assert {"baseline_rmse", "baseline_endpoint", "ridge"} <= set(rows[0]) and rows[0]["ridge"] in real.RIDGE_GRID


def test_naming_the_factor_is_enough_the_problem_gets_the_skill_s_model():
    """reproduce/from_skill fill factor_params.trajectory_prior with the skill's model (learned data, not a task-file
    value) when the settings name the factor and give no model."""
    demos = _letter_demos(6, 7)
    task = _task([{"object": "start", "reference": "initial"}, {"object": "end", "reference": "initial"}])
    skill = learn(task, demos, trajectory=True)
    problem = from_skill(skill, _scene(demos[0]), settings={"factors": ["observation", "trajectory_prior"]})
    assert problem.settings.params("trajectory_prior").model is skill.trajectory
    assert any(term.name.startswith("trajectory_prior") for term in problem.prior_terms + problem.pair_terms
               + problem.slice_terms + problem.difference_terms)


def test_bench_tasks_factor_option_learns_the_model_and_refuses_unknown_names(capsys):
    """``dbnimit bench tasks|robots --factor trajectory_prior`` (how docs/benchmarks.md measures the factor on the robots):
    the task gains the factor beside its own, so learn fits the model; an unknown name exits 2 before any work."""
    from dbnimit.bench.tasks import _skill
    from dbnimit.cli import main

    skill = _skill("whiteboard", 0, False, ("trajectory_prior",))
    assert "trajectory_prior" in skill.task.reproduction.factors and skill.trajectory is not None
    assert _skill("whiteboard", 0, False).trajectory is None
    for bench in ("tasks", "robots"):
        assert main(["bench", bench, "--factor", "no_such_factor", "--contexts", "1"]) == 2
        assert "--factor" in capsys.readouterr().err


def test_skill_files_refuse_the_earlier_model_and_inconsistent_arrays(tmp_path):
    """A version-2 file (the one-frame model) is refused with what to do; a trajectory array of the wrong shape is a
    DataError naming it, not a numpy error at the first condition()."""
    import json

    from dbnimit.errors import DataError
    from dbnimit.fileio import load_npz, save_npz

    demos = _reach_demos(6, 8)
    path = learn(_reach_task(), demos, trajectory=True).save(tmp_path / "s.skill")
    arrays = load_npz(path)
    meta = json.loads(str(arrays["metadata"]))
    assert meta["format_version"] == 3
    old = dict(arrays, metadata=np.array(json.dumps({**meta, "format_version": 2})))
    save_npz(tmp_path / "old.skill", old)
    with pytest.raises(DataError, match="format_version: 2.*learn the skill again"):
        Skill.load(tmp_path / "old.skill")
    broken = dict(arrays)
    broken["trajectory/gain"] = arrays["trajectory/gain"][:, :-2]
    save_npz(tmp_path / "broken.skill", broken)
    with pytest.raises(DataError, match=r"broken.skill: trajectory/gain: expected shape"):
        Skill.load(tmp_path / "broken.skill")
    assert Skill.load(path).trajectory.shape_problem() is None


def test_trajectory_settings_keep_the_joint_step_hinge_of_the_motion_factor_they_replace():
    task = _task([{"object": "start", "reference": "initial"}, {"object": "end", "reference": "initial"}])
    skill = learn(task, _letter_demos(5, 10), trajectory={"ridge": 0.1})
    replaced = trajectory_settings(skill, {"factors": ["observation", "motion"]}).factors
    assert "motion" not in replaced and replaced[-2:] == ("joint_velocity", "trajectory_prior")
    assert "joint_velocity" not in trajectory_settings(skill, {"factors": ["observation"]}).factors
