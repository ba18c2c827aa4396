"""Cylinders and capsules through scene files (load, save, errors naming the file and field) and in PyBullet."""

from __future__ import annotations

import numpy as np
import pytest
from numpy.testing import assert_allclose
from scipy.spatial.transform import Rotation

from dbnimit import geometry
from dbnimit.errors import ConfigError
from dbnimit.execution.contexts import default_context
from dbnimit.execution.scene_io import load_scene, save_scene
from dbnimit.scene import Capsule, Convex, Cylinder

TURN = Rotation.from_euler("xyz", [0.5, 0.2, -0.3]).as_quat()


def _scene_text(obstacles: str) -> str:
    c = default_context("pick_and_place")
    obj, tgt = c.position("object"), c.position("target")
    return (f"task: pick_and_place\nobjects:\n  object: {{position: {obj.tolist()}}}\n"
            f"  target: {{position: {tgt.tolist()}}}\nobstacles:\n{obstacles}")


def test_a_scene_file_with_a_cylinder_and_a_capsule_loads_and_round_trips(tmp_path):
    path = tmp_path / "clutter.yaml"
    path.write_text(_scene_text(
        "  - {cylinder: {center: [0.6, 0.3, 0.85], radius: 0.03, half_length: 0.08}}\n"
        f"  - {{capsule: {{center: [0.7, -0.3, 0.9], radius: 0.02, half_length: 0.05, orientation: {TURN.tolist()}}}}}\n"
        "  - {box: {center: [0.8, 0.0, 0.8], half_extents: [0.02, 0.02, 0.05]}}\n"
        "  - {convex: {vertices: [[0.8, 0.3, 0.75], [0.9, 0.3, 0.75], [0.85, 0.4, 0.75], [0.85, 0.35, 0.9]]}}\n"))
    context, _ = load_scene(path)
    cyl, cap, box, piece = context.obstacles
    assert isinstance(piece, Convex) and piece.vertices.shape == (4, 3)
    assert isinstance(cyl, Cylinder) and isinstance(cap, Capsule) and box.kind == "box"
    assert cyl.radius == 0.03 and cyl.half_length == 0.08 and cyl.orientation is None
    assert_allclose(cap.axis, Rotation.from_quat(TURN).as_matrix()[:, 2])
    back, _ = load_scene(save_scene(tmp_path / "again.yaml", context))
    for a, b in zip(context.obstacles, back.obstacles):
        assert type(a) is type(b)
        probe = np.random.default_rng(0).uniform(0.4, 0.9, (20, 3))
        assert_allclose(geometry.signed_distance(a, probe)[0], geometry.signed_distance(b, probe)[0], atol=1e-12)


@pytest.mark.parametrize("entry, field", [
    ("{cylinder: {center: [0.6, 0.3, 0.85], radius: 0.03}}", r"obstacles\[0\]\.cylinder\.half_length: missing"),
    ("{cylinder: {center: [0.6, 0.3, 0.85], radius: -1, half_length: 0.1}}", r"obstacles\[0\]\.cylinder\.radius: "
                                                                              "expected a number > 0"),
    ("{capsule: {center: [0.6, 0.3], radius: 0.02, half_length: 0.1}}", r"obstacles\[0\]\.capsule\.center: expected"),
    ("{capsule: {center: [0.6, 0.3, 0.9], radius: 0.02, half_length: 0.1, height: 3}}",
     r"obstacles\[0\]\.capsule\.height: unknown field"),
    ("{cylinder: {center: [0.6, 0.3, 0.9], radius: 0.02, half_length: 0.1, orientation: [0, 0, 0]}}",
     r"obstacles\[0\]\.cylinder\.orientation: expected"),
    ("{cone: {center: [0.6, 0.3, 0.9]}}", r"obstacles\[0\]: unknown shape 'cone'"),
    ("{convex: {vertices: [[0, 0, 0], [1, 0, 0], [0, 1, 0]]}}", r"obstacles\[0\]\.convex\.vertices: expected at least 4"),
])
def test_bad_obstacle_fields_name_the_file_and_the_field(tmp_path, entry, field):
    path = tmp_path / "bad.yaml"
    path.write_text(_scene_text(f"  - {entry}\n"))
    with pytest.raises(ConfigError, match=rf"bad.yaml: {field}"):
        load_scene(path)


@pytest.mark.parametrize("shape", [Cylinder(center=[0.0, 0.0, 0.5], radius=0.05, half_length=0.1, orientation=TURN),
                                   Capsule(center=[0.0, 0.0, 0.5], radius=0.04, half_length=0.08, orientation=TURN),
                                   Convex(vertices=np.random.default_rng(3).normal(size=(10, 3)) * 0.06 + [0, 0, 0.5])],
                         ids=lambda s: s.kind)
def test_pybullet_builds_the_shape_the_model_sees(shape):
    """PyBullet's closest distance from small probe balls to the simulated shape equals our signed distance."""
    from dbnimit.sim import World

    rng = np.random.default_rng(1)
    probe_radius = 0.005
    with World(robot=None, floor=False) as world:
        name = world.add_obstacles([shape])[0]
        body = world._body(name).body_id
        p = world.client
        ball = p.createMultiBody(0.0, p.createCollisionShape(p.GEOM_SPHERE, radius=probe_radius))
        for centre in shape.center + rng.uniform(-0.2, 0.2, (30, 3)):
            p.resetBasePositionAndOrientation(ball, centre.tolist(), [0, 0, 0, 1])
            sd = float(geometry.signed_distance(shape, centre[None])[0][0]) - probe_radius
            if sd < 0.003:  # the contact distance of deep penetrations is PyBullet's estimate; keep outside
                continue
            found = [pt[8] for pt in p.getClosestPoints(ball, body, 1.0)]
            assert found and min(found) == pytest.approx(sd, abs=1.5e-3)


def test_the_cluttered_shelf_keeps_the_work_region_clear_and_is_reproducible():
    from dbnimit.execution.contexts import sample_contexts, with_variant
    from dbnimit.task_scene import parse_variants

    for context in sample_contexts("pick_and_place", 3, seed=2):
        shelf = with_variant(context, "shelf")
        again = with_variant(context, "shelf")
        kinds = {o.kind for o in shelf.obstacles}
        assert len(shelf.obstacles) == 20 and kinds == {"box", "cylinder"}
        assert all(np.array_equal(a.center, b.center) for a, b in zip(shelf.obstacles, again.obstacles))
        a, b = context.position("object")[:2], context.position("target")[:2]
        table = context.spec.layout.table
        # points of the work region (pick, place, the transport and 0.3 m of its robot side) at the items' heights
        s, u, z = np.meshgrid(np.linspace(0, 1, 15), np.linspace(0, 0.3, 7), table.top + np.linspace(0.0, 0.2, 5))
        xy = a + s.ravel()[:, None] * (b - a) - np.c_[u.ravel(), np.zeros(u.size)]
        points = np.c_[xy, z.ravel()]
        for ob in shelf.obstacles:
            assert geometry.signed_distance(ob, points)[0].min() >= 0.12 - 1e-9
            bottom = ob.center[2] - (ob.half_length if ob.kind == "cylinder" else ob.half_extents[2])
            assert bottom == pytest.approx(table.top)   # standing on the shelf board
    with pytest.raises(ConfigError, match=r"t.yaml: variants\[0\].obstacles.shelf_clutter.count: expected a whole"):
        parse_variants("t.yaml", [{"name": "s", "label": "s", "obstacles": {
            "shelf_clutter": {"from": "object", "to": "target", "count": 2.5}}}], {"object", "target"})


def test_a_task_file_variant_lists_shapes_and_bad_ones_name_the_item():
    from dbnimit.execution.contexts import default_context, with_variant
    from dbnimit.task import Task
    from dbnimit import tasks

    spec = Task.load(tasks.path("pick_and_place")).to_dict()
    spec["variants"] = [{"name": "pillars", "label": "two pillars", "obstacles": {"shapes": {"items": [
        {"cylinder": {"center": [0.7, 0.0, 0.85], "radius": 0.03, "half_length": 0.1}},
        {"capsule": {"center": [0.7, 0.3, 0.9], "radius": 0.02, "half_length": 0.05}}]}}}]
    task = Task.from_dict(spec, source="t.yaml")
    context = with_variant(default_context(task), "pillars")
    assert [o.kind for o in context.obstacles] == ["cylinder", "capsule"] and context.label == "pillars"
    spec["variants"][0]["obstacles"]["shapes"]["items"][1]["capsule"]["radius"] = 0
    with pytest.raises(ConfigError, match=r"t.yaml: variants\[0\].obstacles.shapes.items\[1\].capsule.radius"):
        Task.from_dict(spec, source="t.yaml")
