"""Obstacle shapes (dbnimit.shapes via dbnimit.geometry): signed distances against brute force over densely sampled
surfaces, gradients and Hessians against finite differences, the broad phase against the full check."""

from __future__ import annotations

import numpy as np
import pytest
from numpy.testing import assert_allclose
from scipy.spatial.transform import Rotation

from dbnimit import geometry
from dbnimit.errors import SceneError
from dbnimit.scene import Box, Capsule, Convex, Cylinder, Scene, Sphere
from dbnimit.shapes import convex_planes_and_triangles

ROT = Rotation.from_euler("xyz", [0.4, -0.3, 0.9]).as_quat()
H = 0.002  # surface sample spacing (m)


def _grid(a: float, b: float, step: float) -> np.ndarray:
    return np.linspace(a, b, max(2, int(np.ceil((b - a) / step)) + 1))


def _circle_samples(radius: float, step: float) -> np.ndarray:
    phi = np.linspace(0, 2 * np.pi, max(8, int(np.ceil(2 * np.pi * radius / step))), endpoint=False)
    return np.stack([np.cos(phi), np.sin(phi)], axis=1) * radius


def _sphere_samples(radius: float, step: float) -> np.ndarray:
    n = int(np.ceil(4 * np.pi * radius ** 2 / step ** 2 * 1.3))
    k = np.arange(n) + 0.5
    z = 1 - 2 * k / n
    phi = np.pi * (1 + 5 ** 0.5) * k
    rr = np.sqrt(1 - z * z)
    return np.stack([rr * np.cos(phi), rr * np.sin(phi), z], axis=1) * radius


def _surface(ob) -> np.ndarray:
    """Points (N, 3) densely covering the shape's surface in the world, from its own parametrisation."""
    if isinstance(ob, Sphere):
        return ob.center + _sphere_samples(ob.radius, H)
    if isinstance(ob, Convex):
        pts = []
        for a, b, c in convex_planes_and_triangles(ob.vertices)[1]:
            n = int(np.ceil(max(np.linalg.norm(b - a), np.linalg.norm(c - a)) / H)) + 1
            u, v = np.meshgrid(np.linspace(0, 1, n + 1), np.linspace(0, 1, n + 1))
            keep = u + v <= 1
            pts.append(a + u[keep][:, None] * (b - a) + v[keep][:, None] * (c - a))
        return np.concatenate(pts)
    R = ob.rotation_matrix()
    if isinstance(ob, Box):
        h = ob.half_extents
        pts = []
        for axis in range(3):
            others = [a for a in range(3) if a != axis]
            u, v = np.meshgrid(_grid(-h[others[0]], h[others[0]], H), _grid(-h[others[1]], h[others[1]], H))
            for sign in (-1, 1):
                face = np.zeros((u.size, 3))
                face[:, others[0]], face[:, others[1]], face[:, axis] = u.ravel(), v.ravel(), sign * h[axis]
                pts.append(face)
        local = np.concatenate(pts)
    elif isinstance(ob, Cylinder):
        ring = _circle_samples(ob.radius, H)
        zs = _grid(-ob.half_length, ob.half_length, H)
        mantle = np.concatenate([np.c_[ring, np.full(len(ring), z)] for z in zs])
        disc = np.concatenate([_circle_samples(r, H) for r in _grid(0, ob.radius, H)[1:]] + [np.zeros((1, 2))])
        local = np.concatenate([mantle] + [np.c_[disc, np.full(len(disc), s * ob.half_length)] for s in (-1, 1)])
    else:
        ring = _circle_samples(ob.radius, H)
        zs = _grid(-ob.half_length, ob.half_length, H)
        mantle = np.concatenate([np.c_[ring, np.full(len(ring), z)] for z in zs])
        ball = _sphere_samples(ob.radius, H)
        caps = [ball[ball[:, 2] >= 0] + [0, 0, ob.half_length], ball[ball[:, 2] <= 0] - [0, 0, ob.half_length]]
        local = np.concatenate([mantle, *caps])
    return ob.center + local @ R.T


def _inside(ob, p: np.ndarray) -> np.ndarray:
    """Membership (N,) from the shape's definition (not from its distance)."""
    if isinstance(ob, Sphere):
        return np.linalg.norm(p - ob.center, axis=1) <= ob.radius
    if isinstance(ob, Convex):
        from scipy.spatial import Delaunay

        return Delaunay(ob.vertices).find_simplex(p) >= 0
    u = (p - ob.center) @ ob.rotation_matrix()
    if isinstance(ob, Box):
        return np.all(np.abs(u) <= ob.half_extents, axis=1)
    if isinstance(ob, Cylinder):
        return (np.hypot(u[:, 0], u[:, 1]) <= ob.radius) & (np.abs(u[:, 2]) <= ob.half_length)
    z = np.clip(u[:, 2], -ob.half_length, ob.half_length)
    return np.linalg.norm(u - np.c_[np.zeros((len(u), 2)), z], axis=1) <= ob.radius


SHAPES = [
    Sphere(center=[0.1, -0.2, 0.3], radius=0.06),
    Box(center=[0.0, 0.1, 0.2], half_extents=[0.05, 0.03, 0.07], orientation=ROT),
    Cylinder(center=[0.2, 0.0, 0.1], radius=0.04, half_length=0.06, orientation=ROT),
    Capsule(center=[-0.1, 0.1, 0.0], radius=0.03, half_length=0.05, orientation=ROT),
    Convex(vertices=np.random.default_rng(9).normal(size=(12, 3)) * 0.05 + [0.0, -0.1, 0.1]),
]


@pytest.mark.parametrize("ob", SHAPES, ids=lambda o: type(o).__name__)
def test_signed_distance_matches_brute_force_over_the_sampled_surface(ob):
    rng = np.random.default_rng(3)
    points = ob.center + rng.uniform(-0.15, 0.15, size=(300, 3))
    surface = _surface(ob)
    nearest = np.array([np.min(np.linalg.norm(surface - p, axis=1)) for p in points])
    inside = _inside(ob, points)
    sd, grad = geometry.signed_distance(ob, points)
    assert inside.any() and (~inside).any()
    assert np.all((sd < 0) == inside)
    # the samples lie on the surface: brute force is never below the true distance, and above it by < a spacing
    assert np.all(nearest - np.abs(sd) >= -1e-9)
    assert np.all(nearest - np.abs(sd) < H)
    # p − sd ∇sd is the closest surface point: within a sample spacing of the sampled surface, and a hair further
    # out along ∇sd is outside
    foot = points - sd[:, None] * grad
    assert max(np.min(np.linalg.norm(surface - f, axis=1)) for f in foot) < H
    assert not np.any(_inside(ob, foot + 1e-6 * grad))


def _numeric(fn, points, eps=1e-6):
    return np.stack([(fn(points + eps * e) - fn(points - eps * e)) / (2 * eps) for e in np.eye(points.shape[1])],
                    axis=-1)


@pytest.mark.parametrize("ob", SHAPES + [Cylinder(center=[0.0, 0.0], radius=0.04, half_length=0.08, orientation=0.5),
                                        Capsule(center=[0.1, 0.0], radius=0.03, half_length=0.05, orientation=-0.7)],
                         ids=lambda o: f"{type(o).__name__}{o.dim}d")
def test_gradient_and_hessian_match_finite_differences(ob):
    rng = np.random.default_rng(4)
    D = ob.dim
    points = ob.center + rng.uniform(-0.15, 0.15, size=(2000, D))
    arr = geometry.ObstacleArrays([ob])
    zeros = np.zeros(len(points), np.intp)
    sd, grad, hess = geometry.pair_distances(arr, points, zeros, hessian=True)
    f = lambda x: geometry.pair_distances(arr, x, zeros, gradient=False)[0]  # noqa: E731
    g = lambda x: geometry.pair_distances(arr, x, zeros)[1]  # noqa: E731
    num_g = _numeric(f, points)
    num_h = _numeric(g, points)
    # away from the kinks (a difference across one is shorter than 1, or the gradient jumps there)
    smooth = (np.abs(np.linalg.norm(num_g, axis=1) - 1) < 1e-6) & np.all(np.abs(num_h) < 1e3, axis=(1, 2)) \
        & (np.abs(sd) > 1e-4)
    assert smooth.mean() > 0.9
    assert_allclose(grad[smooth], num_g[smooth], atol=1e-6)
    assert_allclose(hess[smooth], num_h[smooth], atol=1e-3 * np.abs(num_h[smooth]).max() + 1e-4)
    assert_allclose(np.linalg.norm(grad, axis=1), 1.0, atol=1e-12)
    assert np.any(np.abs(hess[smooth]) > 1.0), "some curved part of the surface should be sampled"


def _clutter(rng, count: int) -> list:
    out = []
    for j in range(count):
        c = rng.uniform(-0.5, 0.5, 3)
        q = Rotation.random(random_state=int(rng.integers(1 << 30))).as_quat()
        kind = j % 5
        if kind == 0:
            out.append(Sphere(center=c, radius=rng.uniform(0.02, 0.06)))
        elif kind == 1:
            out.append(Box(center=c, half_extents=rng.uniform(0.01, 0.08, 3), orientation=q))
        elif kind == 2:
            out.append(Cylinder(center=c, radius=rng.uniform(0.01, 0.05), half_length=rng.uniform(0.02, 0.1), orientation=q))
        elif kind == 3:
            out.append(Capsule(center=c, radius=rng.uniform(0.01, 0.05), half_length=rng.uniform(0.02, 0.1), orientation=q))
        else:
            out.append(Convex(vertices=c + rng.normal(size=(8, 3)) * rng.uniform(0.01, 0.05)))
    return out


@pytest.mark.parametrize("count", [2, 50])   # 2: the direct test of every pair (geometry.DIRECT_OBSTACLES); 50: the grid
def test_broad_phase_returns_the_pairs_of_the_full_check(count):
    rng = np.random.default_rng(5)
    obstacles = _clutter(rng, count)
    arr = geometry.ObstacleArrays(obstacles)
    points = rng.uniform(-0.6, 0.6, size=(40, 25, 3))
    if count < 10:   # around the few obstacles
        points = arr.centers[rng.integers(count, size=(40, 25))] + rng.normal(0.0, 0.15, size=(40, 25, 3))
    within = rng.uniform(0.0, 0.1, size=(25,))  # one threshold per sphere, as the hinge's ρ_s + ε
    full = np.stack([geometry.signed_distance(ob, points)[0] for ob in obstacles], axis=-1)  # (40, 25, 50)
    close = full < within[:, None]
    assert 0 < close.sum() < close.size / 5
    i, o = geometry.near_pairs(arr, points, within)
    assert len(i) < close.size / 2, "the broad phase should leave most pairs out"
    sd = geometry.pair_distances(arr, points.reshape(-1, 3)[i], o, gradient=False)[0]
    keep = sd < np.broadcast_to(within, points.shape[:-1]).reshape(-1)[i]
    found = np.zeros(close.shape, bool).reshape(-1, count)
    found[i[keep], o[keep]] = True
    assert np.array_equal(found.reshape(close.shape), close)
    # distances(within): exact below the threshold, a lower bound at or above it elsewhere
    d, _ = geometry.distances(obstacles, points, within=within)
    assert_allclose(d[close], full[close], atol=1e-12)
    threshold = np.broadcast_to(within[:, None], full.shape)
    assert np.all(d <= full + 1e-12) and np.all(d[~close] >= threshold[~close] - 1e-12)
    exact, _ = geometry.distances(obstacles, points)
    assert_allclose(exact, full, atol=1e-9)


def test_the_hinge_with_its_broad_phase_equals_the_hinge_on_every_pair():
    from dbnimit.inference.problem import make_problem
    from dbnimit.inference.settings import InferenceSettings
    from tests.test_factors import ARM

    rng = np.random.default_rng(6)
    obstacles = [ob for ob in _clutter(rng, 40)]
    obstacles = [Convex(vertices=ob.vertices * 0.8 + [0.3, 0.0, 0.4]) if ob.kind == "convex" else
                 type(ob)(**{**ob.__dict__, "center": ob.center * 0.8 + [0.3, 0.0, 0.4]}) for ob in obstacles]
    p = make_problem(ARM, np.linspace(0, 1, 12), obstacles=obstacles,
                     settings=InferenceSettings(factors=("obstacle",), obstacle_margin=0.05))
    Q = rng.uniform(-1.0, 1.0, (12, ARM.n))
    r, J = p.slice_residuals(Q)
    centers = ARM.centers(Q)
    full = np.stack([geometry.signed_distance(ob, centers)[0] for ob in obstacles], axis=-1) - ARM.sphere_radii[:, None]
    expected = np.maximum(0.0, 0.05 - full) / p.settings.obstacle_sigma
    assert np.count_nonzero(expected) > 10
    assert_allclose(r, expected.reshape(12, -1), atol=1e-9)
    # the Jacobian against central differences of the residual
    eps = 1e-6
    num = np.stack([(p.slice_residuals(Q + eps * e)[0] - p.slice_residuals(Q - eps * e)[0]) / (2 * eps)
                    for e in np.eye(ARM.n)], axis=-1)
    big = np.abs(num).max()
    assert_allclose(J, num, atol=1e-5 * big)


def test_axial_shapes_validate_their_fields():
    with pytest.raises(SceneError, match="Cylinder.radius"):
        Cylinder(center=[0, 0, 0], radius=0.0, half_length=0.1)
    with pytest.raises(SceneError, match="Capsule.half_length"):
        Capsule(center=[0, 0, 0], radius=0.1, half_length="long")
    with pytest.raises(SceneError, match="Cylinder.orientation"):
        Cylinder(center=[0, 0, 0], radius=0.1, half_length=0.1, orientation=[0, 0, 0, 0])
    with pytest.raises(SceneError, match="Convex.vertices: the vertices span no volume"):
        Convex(vertices=[[0, 0, 0], [1, 0, 0], [0, 1, 0], [1, 1, 0]])  # flat
    scene = Scene(obstacles=[Cylinder(center=[0, 0, 1], radius=0.1, half_length=0.2)])
    assert scene.dim == 3 and scene.obstacles[0].kind == "cylinder"
    assert_allclose(scene.obstacles[0].axis, [0, 0, 1])


def test_support_half_width_bounds_each_shape_along_a_direction():
    rng = np.random.default_rng(7)
    for ob in SHAPES:
        surface = _surface(ob)
        for _ in range(5):
            u = rng.normal(size=3)
            u /= np.linalg.norm(u)
            assert geometry.support_half_width(ob, u) == pytest.approx(np.max((surface - ob.center) @ u), abs=H)
