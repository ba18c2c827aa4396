"""Sub-actions in any order (issue 23 item 3): segmentation, the learned partial order, an order never seen."""

from __future__ import annotations

import numpy as np
import pytest

import dbnimit as dbn
from dbnimit.errors import ConfigError, DataError

SAUCER_CUP_PLATE = ["saucer", "cup", "plate"]
PLATE_SAUCER_CUP = ["plate", "saucer", "cup"]


@pytest.fixture(scope="module")
def task():
    return dbn.Task.load("lay_table")


def demos_in_orders(task, orders, seed=0):
    """Keyframe demonstrations of ``task``, the k-th in ``orders[k]`` (instead of the demonstrator's own drawing)."""
    from dbnimit.demonstrator.keyframes import demonstrate_keyframes

    demos = [r.truth for r in demonstrate_keyframes(task, len(orders), seed, orders)]
    assert [d.metadata["order"] for d in demos] == [list(o) for o in orders]
    return demos


def test_segmentation_of_a_keyframe_demonstration_follows_its_known_order(task):
    from dbnimit.demonstrator.keyframes import demonstrate_keyframes
    from dbnimit.subactions import SubactionsSpec, segment_demonstration

    runs = demonstrate_keyframes(task, 3, seed=4)
    for run in runs:
        demo = run.truth
        segments = segment_demonstration(demo, task.subactions)
        assert [s.name for s in segments] == demo.metadata["order"]       # the order the demonstrator drew
        assert [s.held for s in segments] == demo.metadata["order"]       # each sub-action carries its own piece
        assert segments[0].start == 0 and segments[-1].end == len(demo.t) - 1
        for a, b in zip(segments, segments[1:]):
            assert a.end == b.start                                       # the next starts where the last ended
            assert a.release_time < demo.t[a.end] < b.grasp_time
        for s in segments:
            assert demo.t[s.start] <= s.grasp_time < s.release_time <= demo.t[s.end]
            place = "plate_spot" if s.held == "plate" else "saucer_spot"
            end = s.demo.effector.position[-1]
            spot = np.asarray(demo.objects[place].position, float).reshape(-1, 3)[-1]
            # each segment ends with the tool lifted above its piece's place (>= 0.12 m of the 0.14-0.17 m retreat)
            assert np.linalg.norm(end[:2] - spot[:2]) < 0.03 and end[2] - spot[2] > 0.12
            assert s.demo.t[0] == 0.0 and len(s.demo.t) == s.end - s.start + 1
            # in its segment the piece starts where it stood before its grasp
            p = np.asarray(s.demo.objects[s.held].position)
            np.testing.assert_allclose(p[0], np.asarray(demo.objects[s.held].position)[s.start])
        # found from the grasps alone (subactions: from_grasps): the same cuts, named after the grasped objects
        found = segment_demonstration(demo, SubactionsSpec())
        assert [(f.name, f.start, f.end) for f in found] == [(s.held, s.start, s.end) for s in segments]


def test_segmentation_refuses_a_demonstration_without_grasps(task):
    from dbnimit.subactions import segment_demonstration

    demo = demos_in_orders(task, [SAUCER_CUP_PLATE])[0]
    bare = dbn.Demonstration(t=demo.t, effector=demo.effector, objects=demo.objects, name="bare")
    with pytest.raises(DataError, match="bare.*grasp"):
        segment_demonstration(bare, task.subactions)


def test_partial_order_learned_from_demonstrations_in_two_orders(task):
    from dbnimit.subactions import learn_order, segment_demonstration

    demos = demos_in_orders(task, [SAUCER_CUP_PLATE, PLATE_SAUCER_CUP, SAUCER_CUP_PLATE, PLATE_SAUCER_CUP])
    segmented = [segment_demonstration(d, task.subactions) for d in demos]
    order = learn_order(segmented)
    # saucer before cup in both orders; the plate before and after each of them: free
    assert set(order.before) == {("saucer", "cup")}
    assert order.before[("saucer", "cup")].count == 4
    gaps = [next(s for s in segs if s.name == "cup").grasp_time - next(s for s in segs if s.name == "saucer").release_time
            for segs in segmented]
    assert order.before[("saucer", "cup")].gap_mean == pytest.approx(np.mean(gaps))
    assert order.before[("saucer", "cup")].gap_std == pytest.approx(np.std(gaps))
    assert sorted(order.orders()) == sorted([("saucer", "cup", "plate"), ("saucer", "plate", "cup"),
                                             ("plate", "saucer", "cup")])
    assert order.unseen() == [("saucer", "plate", "cup")]
    assert order.allows(["saucer", "plate", "cup"]) and not order.allows(["cup", "saucer", "plate"])
    assert list(order.graph().edges) == [("saucer", "cup")]
    # one order only: a total order, every pair a precedence (the transitive reduction: a chain)
    single = learn_order(segmented[::2])
    assert set(single.before) == {("saucer", "cup"), ("saucer", "plate"), ("cup", "plate")}
    assert set(single.graph().edges) == {("saucer", "cup"), ("cup", "plate")}
    assert single.orders() == [("saucer", "cup", "plate")]
    assert type(order).from_dict(order.to_dict()) == order


def test_a_given_order_is_checked_against_the_learned_one(task):
    from dbnimit.subactions import choose_order, learn_order, segment_demonstration

    demos = demos_in_orders(task, [SAUCER_CUP_PLATE, PLATE_SAUCER_CUP])
    order = learn_order([segment_demonstration(d, task.subactions) for d in demos])
    with pytest.raises(ConfigError, match="'cup' before 'saucer' breaks the learned order"):
        choose_order(order, {}, np.zeros(3), given=["cup", "saucer", "plate"])
    with pytest.raises(ConfigError, match="each of the sub-actions"):
        choose_order(order, {}, np.zeros(3), given=["saucer", "cup"])
    # nearest first, among the ready ones: the cup is nearest but waits for the saucer
    positions = {"cup": np.array([0.0, 0.0, 0.0]), "saucer": np.array([1.0, 0.0, 0.0]), "plate": np.array([0.5, 0, 0])}
    assert choose_order(order, positions, np.zeros(3)) == ["plate", "saucer", "cup"]


def test_task_file_sections_are_checked(task):
    d = task.to_dict()
    assert dbn.Task.from_dict(d, source=task.source) == task
    bad = task.to_dict()
    bad["subactions"] = [{"name": "saucer", "grasps": "saucer_spot"}]
    with pytest.raises(ConfigError, match=r"subactions\[0\]\.grasps: expected a graspable object"):
        dbn.Task.from_dict(bad, source="lay.yaml")
    bad = task.to_dict()
    bad["demonstrator"]["before"] = [["saucer", "cup"], ["cup", "saucer"]]
    with pytest.raises(ConfigError, match="demonstrator.before: expected an order without a cycle"):
        dbn.Task.from_dict(bad, source="lay.yaml")
    from dbnimit.demonstrator.keyframes import demonstrate_keyframes

    with pytest.raises(ConfigError, match="keeping saucer before cup; got cup, saucer, plate"):
        demonstrate_keyframes(task, 1, 0, [["cup", "saucer", "plate"]])
    found = task.to_dict()
    found["subactions"] = "from_grasps"
    assert dbn.Task.from_dict(found).subactions.found


@pytest.mark.slow
def test_an_order_never_demonstrated_as_a_whole_is_reproduced(task, tmp_path):
    """Learned from demonstrations in the orders saucer-cup-plate and plate-saucer-cup only, reproduced as
    saucer-plate-cup in a new context and simulated: every piece laid, the cup on the saucer."""
    from dbnimit.execution.contexts import sample_contexts
    from dbnimit.subactions import SubactionSkills, chain, learn_subactions

    demos = demos_in_orders(task, [SAUCER_CUP_PLATE, PLATE_SAUCER_CUP] * 3, seed=1)
    learned = learn_subactions(task, demos)
    assert ("saucer", "plate", "cup") in learned.order.unseen()
    learned.save(tmp_path)
    loaded = SubactionSkills.load(tmp_path, task)
    assert loaded.order == learned.order and set(loaded.skills) == set(learned.skills)
    context = sample_contexts(task, 1, seed=57)[0]
    result = chain.run(task, context=context, order=["saucer", "plate", "cup"], video=False, learned=loaded)
    assert result.sequence.order == ["saucer", "plate", "cup"]
    assert result.order == ["saucer", "plate", "cup"]                     # as the simulated gripper took them
    assert result.outcome.success, result.outcome.failed
    assert result.outcome.metrics["cup_error_m"] < 0.02 and result.outcome.metrics["place_error_m"] < 0.02
    from dbnimit.execution.contexts import body_pose

    for name, scene, ctx in zip(result.sequence.order, result.sequence.scenes, result.sequence.contexts):
        others = [p for p in ("saucer", "cup", "plate") if p != name and not (name, p) == ("cup", "saucer")]
        centres = [o.center for o in scene.obstacles]            # every other piece where the earlier plans left it
        for piece in others:
            assert any(np.allclose(c, body_pose(ctx, piece)[0]) for c in centres), (name, piece)


@pytest.fixture(scope="module")
def learned(task):
    from dbnimit.subactions import learn_subactions

    return learn_subactions(task, demos_in_orders(task, [SAUCER_CUP_PLATE, PLATE_SAUCER_CUP, ["saucer", "plate", "cup"]]))


def test_the_other_pieces_are_obstacles_of_a_subaction_where_they_stand(task, learned):
    """The cup's sub-action after the saucer was laid: the plate (not yet moved) an obstacle where it stands, the
    saucer a support at its place, the cup itself nowhere; in the problem the carried cup counts against the plate."""
    from dataclasses import replace

    from dbnimit.execution.contexts import body_pose, sample_contexts
    from dbnimit.inference.adapter import from_skill
    from dbnimit.subactions.pieces import piece_scene

    ctx = sample_contexts(task, 1, seed=7)[0]
    saucer_p, saucer_q = ctx.objects["saucer"]
    spot = ctx.position("saucer_spot")
    laid = replace(ctx, objects={**ctx.objects, "saucer": (np.r_[spot[:2], saucer_p[2]], saucer_q)})
    pieces = ["saucer", "cup", "plate"]

    first = piece_scene(ctx, "saucer", pieces, "default", None)       # nothing laid yet: cup and plate where drawn
    assert [o.kind for o in first.obstacles] == ["cylinder", "box"] and len(first.supports) == 1   # the table
    cup = first.obstacles[0]
    np.testing.assert_allclose(cup.center, body_pose(ctx, "cup")[0])
    assert cup.radius == pytest.approx(0.02) and cup.half_length == pytest.approx(0.03)
    np.testing.assert_allclose(first.obstacles[1].center, body_pose(ctx, "plate")[0])

    scene = piece_scene(laid, "cup", pieces, "default", None)
    (plate,) = scene.obstacles
    np.testing.assert_allclose(plate.center, body_pose(ctx, "plate")[0])
    np.testing.assert_allclose(plate.half_extents, np.asarray(task.bodies["plate"].size) / 2)
    table, saucer = scene.supports
    np.testing.assert_allclose(saucer.center[:2], spot[:2])           # the saucer where it was laid, not where drawn
    assert np.linalg.norm(saucer.center[:2] - saucer_p[:2]) > 0.2

    problem = from_skill(learned.skills["cup"], scene)
    by_place = {tuple(np.round(o.center, 6)): o for o in problem.obstacles}
    assert not by_place[tuple(np.round(plate.center, 6))].support
    assert by_place[tuple(np.round(saucer.center, 6))].support
    assert problem.carried is not None and problem.carried[0] == "cup"   # its spheres count against the plate


def test_contacts_with_other_pieces_are_counted_per_subaction(task):
    """A made-up execution: the arm touches the plate while the saucer is laid (a contact), the cup while the cup is
    laid (its own: none), the carried cup touches the saucer it is put on (none) and the plate (a contact)."""
    from types import SimpleNamespace

    from dbnimit.subactions.contacts import piece_contacts

    t = np.arange(10.0)
    far = np.full(10, 0.1)
    arm = {"saucer": far.copy(), "cup": far.copy(), "plate": far.copy()}
    carried = {"saucer": far.copy(), "cup": far.copy(), "plate": far.copy()}
    arm["plate"][2] = -0.003          # while laying the saucer (slices 0-4, t 0-4)
    arm["cup"][7] = -0.01             # while laying the cup: its own object
    carried["saucer"][8] = -0.002     # the cup comes down onto the saucer
    carried["plate"][6] = 0.0         # the cup grazes the plate
    execution = SimpleNamespace(t=t, slice_times=np.arange(10.0), body_distance=arm, carried_distance=carried)
    plan = SimpleNamespace(extras={"subactions": [{"name": "saucer", "first": 0, "last": 4},
                                                  {"name": "cup", "first": 5, "last": 9}]})
    found = piece_contacts(execution, plan, {"saucer": "saucer", "cup": "cup", "plate": "plate"}, task)
    assert [(c.subaction, c.by, c.piece) for c in found] == [("saucer", "arm", "plate"), ("cup", "cup", "plate")]
    assert found[0].depth == pytest.approx(0.003) and found[0].time == 2.0
