"""The bench's random spheres: the hand kept clear while it pours (its pose is the task's there), and a sphere
drawn farther from the path only when no sphere fits nearer."""

from __future__ import annotations

import numpy as np
from scipy.spatial.transform import Rotation

from dbnimit.bench import _path_spheres as ps
from dbnimit.execution.contexts import default_context

L = 40


def test_the_pour_is_the_slices_the_bottle_tilts_past_the_asked_angle_and_half_of_it_is_work():
    context = default_context("pouring")
    bottle = context.position("bottle")
    tilt = np.r_[np.zeros(10), np.linspace(0, 100, 10), np.full(10, 100), np.linspace(100, 0, 10)]   # degrees
    tool_R = Rotation.from_euler("x", tilt[:, None], degrees=True).as_matrix()
    tool_p = np.tile(bottle, (L, 1))
    grasp = np.r_[np.zeros(5), np.ones(L - 5)]                  # takes the bottle at slice 5, never lets go
    pour = ps.tilted_slices(context, tool_p, tool_R, grasp)
    half = ps.tilted_slices(context, tool_p, tool_R, grasp, 0.5)
    assert np.array_equal(pour, tilt >= 70 - 1e-9) and np.array_equal(half, tilt >= 35 - 1e-9)
    assert not ps.tilted_slices(default_context("pick_and_place"), tool_p, tool_R, grasp).any()  # no tilted_over


def test_a_sphere_is_drawn_in_the_next_ring_only_when_the_work_leaves_no_room_nearer_the_path():
    path = np.c_[np.linspace(0.3, 0.6, 50), np.zeros(50), np.full(50, 1.0)]
    rng = np.random.default_rng(0)
    near, = ps.draw_spheres(path, [], np.zeros((0, 3)), np.zeros(0), 0.02, 1, rng)
    gap = np.min(np.linalg.norm(path - near.center, axis=1))
    assert gap <= ps.SPHERE_RINGS[0][1] + 1e-9
    # the hand's spheres at the work slices fill a 6 cm tube around the whole path: the first ring has no room
    work = path[::2]
    far, = ps.draw_spheres(path, [], np.zeros((0, 3)), np.zeros(0), 0.02, 1, np.random.default_rng(0),
                           work_centers=work, work_radii=np.full(len(work), 0.06 - 0.05))
    gap = np.min(np.linalg.norm(path - far.center, axis=1))
    assert ps.SPHERE_RINGS[0][1] < gap <= ps.SPHERE_RINGS[-1][1] + 1e-9
    assert np.min(np.linalg.norm(work - far.center, axis=1) - 0.01 - far.radius) >= 0.02


def test_a_sphere_is_drawn_beyond_the_middle_of_the_horizon_only_when_the_middle_has_no_room():
    path = np.c_[np.linspace(0.0, 1.2, 50), np.zeros(50), np.full(50, 1.0)]
    k = np.arange(50)
    middle = (k >= np.ceil(ps.SPHERE_WINDOW[0] * 49)) & (k <= np.floor(ps.SPHERE_WINDOW[1] * 49))
    # the hand's spheres fill an 8 cm tube around the middle of the path: no ring there (≤ 10 cm) has room
    work = path[middle]
    sphere, = ps.draw_spheres(path, [], np.zeros((0, 3)), np.zeros(0), 0.02, 1, np.random.default_rng(0),
                              work_centers=work, work_radii=np.full(len(work), 0.08))
    nearest = int(np.argmin(np.linalg.norm(path - sphere.center, axis=1)))
    assert not middle[nearest]
    assert np.min(np.linalg.norm(work - sphere.center, axis=1) - 0.08 - sphere.radius) >= 0.02
    # a draw the middle has room for never leaves it (the draws that fitted there are unchanged)
    for seed in range(5):
        free, = ps.draw_spheres(path, [], np.zeros((0, 3)), np.zeros(0), 0.02, 1, np.random.default_rng(seed))
        assert middle[int(np.argmin(np.linalg.norm(path - free.center, axis=1)))]


def test_a_set_whose_first_sphere_took_the_room_of_the_second_is_drawn_again():
    """The second sphere fits only when the first lies in the path's far half: a first sphere drawn in the near
    half leaves no room, and the set is drawn again from its first instead of refusing the scene."""
    path = np.c_[np.linspace(0.0, 1.0, 50), np.zeros(50), np.full(50, 1.0)]
    blocked = []

    def accept(spheres) -> bool:
        if len(spheres) < 2:
            return True
        blocked.append(spheres[0].center[0] <= 0.5)
        return not blocked[-1]

    for seed in range(6):
        first, second = ps.draw_spheres(path, [], np.zeros((0, 3)), np.zeros(0), 0.02, 2,
                                        np.random.default_rng(seed), accept=accept)
        assert first.center[0] > 0.5
    assert any(blocked)      # some sets started in the near half and were drawn again


def _zigzag(context, L: int = 120) -> np.ndarray:
    """Tool points (L, 3) wiping the board in vertical strokes (a sponge's width apart), on its surface."""
    size = context.size("board")[:2]
    xs = np.linspace(0.05, size[0] - 0.05, 4)
    corners = []
    for i, x in enumerate(xs):
        ys = (0.03, size[1] - 0.03) if i % 2 == 0 else (size[1] - 0.03, 0.03)
        corners += [(x, ys[0]), (x, ys[1])]
    s = np.linspace(0, len(corners) - 1, L)
    k = np.minimum(s.astype(int), len(corners) - 2)
    local = (1 - (s - k))[:, None] * np.array(corners)[k] + (s - k)[:, None] * np.array(corners)[k + 1]
    R = Rotation.from_quat(context.orientation("board"))
    return R.apply(np.c_[local, np.zeros(L)]) + context.position("board")


def test_spheres_that_leave_the_free_plan_less_than_the_asked_coverage_are_not_drawn():
    from dbnimit.scene import Sphere

    context = default_context("whiteboard")
    covers, = ps._success_predicates(context, "covers")
    tool = _zigzag(context)
    centres, active = tool[:, None, :], np.ones((len(tool), 1), bool)   # the hand: one 1 cm sphere at the tool
    kept = ps.coverage_kept(context, covers, tool, centres, np.array([0.01]), active, 0.01)
    assert kept([])                                                       # the free zig-zag wipes >= 90 %
    middle = context.position("board") + Rotation.from_quat(context.orientation("board")).apply(
        np.r_[context.size("board")[:2] / 2, 0.0])
    assert not kept([Sphere(center=middle, radius=0.08)])                 # in front of the board's middle
    assert kept([Sphere(center=middle + [0.0, 0.0, 0.5], radius=0.08)])   # half a metre above it
