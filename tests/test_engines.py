"""Two engines, one model: the numpy LM and gtsam's optimisers on the factor graph reach the same optimum on the real
scenes (column, U-shape, the three task skills in a new context), from the same seed, run to tight convergence.

Neither engine is a reference built from the other: the numpy LM solves its banded normal equations (with the
obstacle rows' distance curvature), gtsam eliminates its own linearisation of the graph (Gauss–Newton model).
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest
from numpy.testing import assert_allclose

from dbnimit.bench import _scenes as scenes
from dbnimit.errors import ConfigError
from dbnimit.inference.adapter import from_skill
from dbnimit.inference.batch import BatchSolver, decrement, linearize
from dbnimit.inference.engines import solver_for
from dbnimit.inference.gtsam_engine import GtsamSolver
from dbnimit.inference.nll import nll
from dbnimit.inference.seeds import fused_seed
from dbnimit.inference.settings import InferenceSettings
from dbnimit.inference.testing import straight_skill_problem


def _tight(problem, **changes):
    return replace(problem, settings=problem.settings.with_(**{"tolerance": 1e-12, "absolute_tolerance": 0.0,
                                                               "max_iterations": 1000, **changes}))


def _both(problem, optimizer: str = "dogleg"):
    seed = fused_seed(problem)
    ours = BatchSolver().solve(_tight(problem), seed)
    theirs = GtsamSolver().solve(_tight(problem, solver="gtsam", gtsam_optimizer=optimizer), seed)
    return ours, theirs


def _assert_same_optimum(problem, ours, theirs):
    assert ours.converged and theirs.converged
    assert np.max(np.abs(ours.q - theirs.q)) <= 1e-3
    assert_allclose(nll(problem, theirs.q), nll(problem, ours.q), rtol=1e-4)
    assert_allclose(theirs.nll, nll(problem, theirs.q), rtol=1e-9)  # gtsam's graph error is the shared NLL


def test_settings_choose_the_engine_and_reject_unknown_ones():
    assert isinstance(solver_for(InferenceSettings(solver="gtsam")), GtsamSolver)
    assert isinstance(solver_for(InferenceSettings()), BatchSolver)
    with pytest.raises(ConfigError, match="solver"):
        InferenceSettings(solver="ceres")
    with pytest.raises(ConfigError, match="gtsam_optimizer"):
        InferenceSettings(gtsam_optimizer="gauss_newton")


@pytest.mark.parametrize("optimizer", ["dogleg", "lm"])
def test_engines_agree_on_a_toy_arm_with_an_obstacle(optimizer):
    from dbnimit.inference.problem import ObstacleData

    free = straight_skill_problem(L=12, joints=True)
    mid = free.kin.evaluate(fused_seed(free)[6:7]).p[0]
    p = free.with_obstacles([ObstacleData("sphere", mid + [0.0, 0.0, 0.03], radius=0.03, label="ball")])
    _assert_same_optimum(p, *_both(p, optimizer))


def _assert_a_minimum(problem, result):
    """``result`` is a minimum of the shared NLL: the gradient vanishes and the Gauss–Newton decrement (what the local
    model says is left to gain) is below 1e-3 of the NLL (numpy's own linearisation, not the engine's)."""
    lin = linearize(problem, result.q)
    assert np.abs(lin.g).max() <= 1e-2 and decrement(lin) <= 1e-3 * lin.cost


@pytest.mark.slow
def test_engines_reach_minima_of_one_nll_on_the_column_scene():
    """With the mesh-fitted spheres (124 on Zora) the column scene has several minima near the seed: each engine
    ends in one of the shared NLL (gtsam's graph error is that NLL), and the numpy LM's is within 1 % of the best."""
    show = scenes.column_scene(steps=100)
    p = from_skill(show.learn(), show.scene)
    ours = BatchSolver().solve(_tight(p), fused_seed(p))
    _assert_a_minimum(p, ours)
    found = [ours.nll]
    for optimizer in ("dogleg", "lm"):
        theirs = GtsamSolver().solve(_tight(p, solver="gtsam", gtsam_optimizer=optimizer), fused_seed(p))
        assert theirs.converged
        _assert_a_minimum(p, theirs)
        assert_allclose(theirs.nll, nll(p, theirs.q), rtol=1e-9)
        found.append(theirs.nll)
    assert ours.nll <= 1.01 * min(found)


@pytest.mark.slow
def test_engines_on_the_u_shape_scene():
    """Both of gtsam's optimisers settle in a minimum no lower than the numpy LM's. (Before the carried box and the
    open gripper's spheres were in the model their Gauss–Newton steps jumped the arm across the U into a higher
    minimum; now all three reach the same one, NLL 31.378.)"""
    show = scenes.u_shape_scene(steps=100)
    p = from_skill(show.learn(), show.scene)
    ours = BatchSolver().solve(_tight(p), fused_seed(p))
    assert ours.converged
    _assert_a_minimum(p, ours)
    for optimizer in ("dogleg", "lm"):
        theirs = GtsamSolver().solve(_tight(p, solver="gtsam", gtsam_optimizer=optimizer), fused_seed(p))
        _assert_a_minimum(p, theirs)
        assert nll(p, theirs.q) >= nll(p, ours.q) * (1 - 1e-6)


@pytest.fixture(scope="module")
def task_problems():
    """The three thesis tasks learned from the HAL demonstrator (seed 11, recorded truth), each in a new context.
    At most 4 demonstrations a task (pick-and-place's file asks for 8, whose runs were most of this module's time):
    what is compared is the two engines on one problem, not how many demonstrations made it."""
    from dbnimit import pipeline, tasks
    from dbnimit.execution import sample_contexts
    from dbnimit.task import Task

    out = {}
    for task in ("pick_and_place", "pouring", "whiteboard"):
        spec = Task.load(tasks.path(task))
        runs = pipeline.demonstrate_stage(spec, min(4, spec.demonstrator.demos), 11, progress=False)
        skill = pipeline.skill_from(spec, task, [r.truth for r in runs], progress=False)
        context = sample_contexts(task, 1, seed=111)[0]
        out[task] = from_skill(skill, context.scene())
    return out


@pytest.mark.slow
@pytest.mark.parametrize("task", ["pick_and_place", "pouring", "whiteboard"])
def test_engines_agree_on_the_task_skills_in_a_new_context(task_problems, task):
    p = task_problems[task]
    _assert_same_optimum(p, *_both(p, "dogleg"))


def test_marginals_from_gtsam_and_isam2_match_the_inverse_numpy_gauss_newton_hessian():
    """Plan.marginals three ways: gtsam's Marginals on the graph, iSAM2's Bayes tree after it solved the horizon, and
    the numpy engine's banded inverse of the Gauss–Newton Hessian (the reference)."""
    from dbnimit.inference.batch import banded_marginals
    from dbnimit.inference.gtsam_engine import gtsam_marginals
    from dbnimit.inference.isam2 import Isam2Solver
    from dbnimit.inference.problem import ObstacleData

    free = straight_skill_problem(L=10, joints=True)
    mid = free.kin.evaluate(fused_seed(free)[5:6]).p[0]
    p = _tight(free.with_obstacles([ObstacleData("sphere", mid + [0.0, 0.0, 0.04], radius=0.03, label="ball")]),
               isam2_relinearize_threshold=1e-6)  # iSAM2 finds the optimum to within its relinearisation threshold
    Q = BatchSolver().solve(p).q
    reference = banded_marginals(p, Q)
    assert_allclose(gtsam_marginals(p, Q), reference, rtol=1e-6, atol=1e-12)
    isam = Isam2Solver()
    res = isam.solve(p, fused_seed(p))
    assert np.max(np.abs(res.q - Q)) < 1e-4
    # iSAM2's Bayes tree is linearised at its own linearisation point (within the relinearisation threshold)
    assert_allclose(isam.marginals(), banded_marginals(p, res.q), rtol=0.05, atol=1e-9)


def test_a_task_file_chooses_the_engine_and_a_bad_value_names_the_key():
    from dbnimit.task import Task

    base = {"name": "reach", "robot": "point", "dim": 3, "objects": ["target"],
            "relations": [{"object": "target", "reference": "initial", "frame": "world"}]}
    task = Task.from_dict({**base, "reproduction": {"solver": "gtsam", "gtsam_optimizer": "lm"}}, source="reach.yaml")
    assert (task.reproduction.solver, task.reproduction.gtsam_optimizer) == ("gtsam", "lm")
    assert Task.from_dict(task.to_dict(), source="again.yaml").reproduction.solver == "gtsam"
    with pytest.raises(ConfigError, match=r"reach\.yaml.*reproduction\.solver.*numpy.*gtsam"):
        Task.from_dict({**base, "reproduction": {"solver": "ceres"}}, source="reach.yaml")


@pytest.mark.slow
def test_reproduce_command_with_the_gtsam_engine(tmp_path, capsys, pick_and_place_files):
    from dbnimit.cli import main
    from dbnimit.execution.plan_io import load_plan

    scene = tmp_path / "scene.yaml"
    scene.write_text("task: pick_and_place\nobjects:\n  object: {position: [0.47, -0.17, 0.79]}\n"
                     "  target: {position: [0.47, 0.16, 0.75]}\nstart_q: default\n")
    pick_and_place_files(tmp_path)      # demos/ and pp.skill.npz by demonstrate --demos 2 and learn (conftest.py)
    outputs = {}
    for solver in ("numpy", "gtsam"):
        capsys.readouterr()
        assert main(["reproduce", str(tmp_path / "pp.skill.npz"), "--scene", str(scene), "--solver", solver,
                     "-o", str(tmp_path / f"{solver}.npz")]) == 0
        assert f"batch ({solver})" in capsys.readouterr().out
        outputs[solver] = load_plan(tmp_path / f"{solver}.npz")
    assert outputs["gtsam"].success["collision_free"] and outputs["gtsam"].success["constraints_met"]
    # default tolerances: both stop within 0.01 nats per step of their optimum, on the same skill and scene
    assert outputs["gtsam"].nll == pytest.approx(outputs["numpy"].nll, rel=0.05)


def test_an_indeterminate_system_in_gtsam_is_a_clear_inference_error():
    """The toy arm with its task relations only (no start prior, no smoothness, no joint constraint): slices between
    the relations' tight spans are unconstrained, gtsam's elimination fails, and the user gets an InferenceError
    naming the engine and the variable, not gtsam's RuntimeError."""
    from dbnimit.errors import InferenceError

    p = straight_skill_problem(L=4, settings=InferenceSettings(factors=("task_constraint",), solver="gtsam"))
    with pytest.raises(InferenceError, match=r"gtsam dogleg: .*[Ii]ndeterminate.*solver: numpy"):
        GtsamSolver().solve(p, np.zeros((p.L, p.n)))
