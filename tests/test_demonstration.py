"""Demonstration: validation of every field, resampling, the NPZ format, and the pbdlib loaders."""

from __future__ import annotations

import zipfile
from pathlib import Path

import numpy as np
import pytest
from numpy.testing import assert_allclose, assert_array_equal
from scipy.spatial.transform import Rotation

import dbnimit as dbn
from dbnimit import pbdlib
from dbnimit.demonstration import FORMAT_VERSION, Demonstration, Trajectory
from dbnimit.errors import DataError


def make_demo(T: int = 20, dim: int = 3, name: str = "demo_00", seed: int = 0) -> Demonstration:
    rng = np.random.default_rng(seed)
    t = np.cumsum(rng.uniform(0.05, 0.15, T))
    quats = Rotation.random(T, random_state=seed).as_quat() if dim == 3 else rng.uniform(-3, 3, T)
    return Demonstration(
        t,
        effector=Trajectory(rng.normal(size=(T, dim)), quats),
        objects={
            "mug": Trajectory(rng.normal(size=(T, dim))),
            "table": Trajectory(np.arange(dim, dtype=float), [0, 0, 0, 1] if dim == 3 else 0.5),
        },
        joints=rng.uniform(-np.pi, np.pi, (T, 4)),
        grasp=(np.arange(T) >= T // 2).astype(float),
        name=name,
        metadata={"operator": "test", "rate_hz": 10},
    )


# ------------------------------------------------------------------------------------- validation
def test_constant_object_and_frame_are_broadcast():
    d = make_demo(T=7)
    assert d.dim == 3 and d.length == 7
    assert d.objects["table"].position.shape == (7, 3)
    assert_array_equal(d.objects["table"].position[4], [0, 1, 2])
    assert_array_equal(d.objects["table"].rotation_matrices(), np.broadcast_to(np.eye(3), (7, 3, 3)))
    assert d.objects["mug"].rotation_matrices() is None
    d2 = make_demo(T=5, dim=2)
    R = d2.objects["table"].rotation_matrices()
    assert R.shape == (5, 2, 2)
    assert_allclose(R[0], [[np.cos(0.5), -np.sin(0.5)], [np.sin(0.5), np.cos(0.5)]])


def test_arrays_are_read_only_and_fields_frozen():
    d = make_demo()
    with pytest.raises(ValueError):
        d.effector.position[0, 0] = 1.0
    with pytest.raises(ValueError):
        d.t[0] = -1.0
    with pytest.raises(AttributeError):
        d.name = "other"  # type: ignore[misc]
    with pytest.raises(TypeError):
        d.objects["new"] = d.effector  # type: ignore[index]


def test_quaternions_are_normalised():
    T = 4
    q = np.tile([0.0, 0.0, 0.0, 2.0], (T, 1))
    d = Demonstration(np.arange(T, dtype=float), effector=Trajectory(np.zeros((T, 3)), q))
    assert_allclose(np.linalg.norm(d.effector.orientation, axis=1), 1.0)


@pytest.mark.parametrize(
    "change, message",
    [
        (dict(t=np.arange(19.0)), "demo_03: effector.position: expected shape (19, 3), got (20, 3)"),
        (dict(t=np.r_[np.arange(10.0), np.arange(9.0, 19.0)]), "demo_03: t: expected strictly increasing time"),
        (dict(t=np.r_[np.nan, np.arange(1.0, 20.0)]), "demo_03: t: expected finite values"),
        (dict(t=np.array([0.0])), "expected at least 2 time steps"),
        (dict(effector=Trajectory(np.zeros((20, 4)))), "demo_03: effector.position: expected shape (20, 2) or (20, 3)"),
        (dict(effector=Trajectory(np.zeros((20, 3)), np.zeros((20, 4)))),
         "demo_03: effector.orientation: expected unit xyzw quaternions, found a near-zero quaternion at step 0"),
        (dict(effector=Trajectory(np.zeros((20, 3)), np.zeros((20, 3)))),
         "demo_03: effector.orientation: expected shape (20, 4), got (20, 3)"),
        (dict(objects={"mug": Trajectory(np.zeros((19, 3)))}),
         "demo_03: objects['mug'].position: expected shape (20, 3), got (19, 3)"),
        (dict(objects={"mug": Trajectory(np.zeros((20, 2)))}),
         "demo_03: objects['mug'].position: expected shape (20, 3) (the effector's dimension), got (20, 2)"),
        (dict(objects={"mug": Trajectory(np.full((20, 3), np.inf))}), "objects['mug'].position: expected finite"),
        (dict(objects={"a/b": Trajectory(np.zeros(3))}), "demo_03: objects: expected names"),
        (dict(objects={"mug": np.zeros((20, 3))}), "demo_03: objects['mug']: expected a Trajectory"),
        (dict(joints=np.zeros((20,))), "demo_03: joints: expected shape (20, N), got (20,)"),
        (dict(joints=np.zeros((20, 0))), "demo_03: joints: expected shape (20, n) with n >= 1"),
        (dict(joints=np.zeros((18, 2))), "demo_03: joints: expected shape (20, N), got (18, 2)"),
        (dict(grasp=np.full(20, 2.0)), "demo_03: grasp: expected values in [0, 1]"),
        (dict(grasp=np.zeros(21)), "demo_03: grasp: expected shape (20,), got (21,)"),
        (dict(metadata={"x": object()}), "demo_03: metadata: expected a JSON-serialisable mapping"),
        (dict(name=""), "name: expected a non-empty string"),
    ],
)
def test_validation_errors_name_the_field(change, message):
    T = 20
    kwargs = dict(t=np.arange(T, dtype=float), effector=Trajectory(np.zeros((T, 3))), name="demo_03")
    kwargs.update(change)
    with pytest.raises(DataError) as info:
        Demonstration(**kwargs)
    assert message in str(info.value)


def test_2d_orientation_must_be_angles():
    T = 5
    with pytest.raises(DataError, match=r"effector.orientation: expected shape \(5,\), got \(5, 4\)"):
        Demonstration(np.arange(T, dtype=float), effector=Trajectory(np.zeros((T, 2)), np.zeros((T, 4))), name="d")


# ------------------------------------------------------------------------------------- resampling
def test_resample_at_own_times_is_exact():
    d = make_demo()
    r = d.resample(d.t)
    for a, b in [(r.effector.position, d.effector.position), (r.effector.orientation, d.effector.orientation),
                 (r.joints, d.joints), (r.grasp, d.grasp), (r.objects["mug"].position, d.objects["mug"].position)]:
        assert_array_equal(a, b)


def test_resample_interpolation_rules():
    t = np.array([0.0, 1.0, 2.0])
    q = Rotation.from_euler("z", [[0.0], [90.0], [90.0]], degrees=True).as_quat()
    d = Demonstration(
        t,
        effector=Trajectory(np.array([[0.0, 0, 0], [2.0, 0, 0], [2.0, 4.0, 0]]), q),
        joints=np.array([[3.0], [-3.0], [-3.0]]),       # crosses ±pi: the short way is +0.28 rad
        grasp=np.array([0.0, 1.0, 1.0]),
    )
    r = d.resample(np.array([0.5, 0.75, 1.5]))
    assert_allclose(r.effector.position, [[1.0, 0, 0], [1.5, 0, 0], [2.0, 2.0, 0]])
    angles = Rotation.from_quat(r.effector.orientation).as_euler("xyz", degrees=True)[:, 2]
    assert_allclose(angles, [45.0, 67.5, 90.0], atol=1e-9)
    short = 2 * np.pi - 6.0
    assert_allclose(r.joints[:2, 0], [3.0 + 0.5 * short, 3.0 + 0.75 * short])
    assert_array_equal(r.grasp, [1.0, 1.0, 1.0])             # 0/1 signal: nearest sample (0.5 rounds up)
    assert_array_equal(d.resample(np.array([0.25, 0.4])).grasp, [0.0, 0.0])
    p = Demonstration(t, effector=Trajectory(np.zeros((3, 2)), np.array([3.0, -3.0, 0.0])), grasp=[0.0, 0.4, 1.0])
    rp = p.resample(np.array([0.5, 1.5]))
    assert_allclose(rp.grasp, [0.2, 0.7])                     # probability: linear
    assert_allclose(rp.effector.orientation[0], 3.0 + 0.5 * short)   # 2-D angle along the shorter arc


def test_resample_with_warp_and_range_check():
    d = make_demo()
    at = np.r_[d.t[:5], np.full(3, d.t[5]), d.t[6:]]
    t_new = np.linspace(0.0, 1.0, at.size)
    r = d.resample(t_new, at=at)
    assert_array_equal(r.t, t_new)
    assert_array_equal(r.effector.position[5:8], np.broadcast_to(d.effector.position[5], (3, 3)))
    with pytest.raises(DataError, match="expected times within"):
        d.resample(np.array([d.t[0] - 1.0, d.t[1]]))
    with pytest.raises(DataError, match="non-decreasing"):
        d.resample(np.linspace(0, 1, 3), at=d.t[[2, 1, 3]])


# ------------------------------------------------------------------------------------------ files
def _assert_same(a: Demonstration, b: Demonstration) -> None:
    assert a.name == b.name and dict(a.metadata) == dict(b.metadata) and list(a.objects) == list(b.objects)
    assert_array_equal(a.t, b.t)
    for ta, tb in [(a.effector, b.effector)] + [(a.objects[k], b.objects[k]) for k in a.objects]:
        assert_array_equal(ta.position, tb.position)
        if ta.orientation is None:
            assert tb.orientation is None
        else:
            assert_array_equal(ta.orientation, tb.orientation)
    for x, y in [(a.joints, b.joints), (a.grasp, b.grasp)]:
        assert (x is None) == (y is None)
        if x is not None:
            assert_array_equal(x, y)


@pytest.mark.parametrize("dim", [2, 3])
def test_save_load_round_trip_is_exact(tmp_path, dim):
    demos = [make_demo(dim=dim, name=f"demo_{i:02d}", seed=i) for i in (2, 0, 1)]
    demos.append(Demonstration(np.arange(3.0), effector=Trajectory(np.zeros((3, dim))), name="bare"))
    paths = dbn.save_demonstrations(tmp_path, demos)
    assert [p.name for p in paths] == ["demo_02.npz", "demo_00.npz", "demo_01.npz", "bare.npz"]
    loaded = dbn.load_demonstrations(tmp_path)
    assert [d.name for d in loaded] == ["bare", "demo_00", "demo_01", "demo_02"]   # sorted by file name
    by_name = {d.name: d for d in demos}
    for d in loaded:
        _assert_same(d, by_name[d.name])
    with np.load(paths[0], allow_pickle=False) as data:   # the documented keys are there, no pickle needed
        assert int(data["format_version"]) == FORMAT_VERSION
        assert {"t", "effector/position", "objects/mug/position", "objects/table/orientation", "joints"} <= set(data)


def test_empty_or_missing_folder(tmp_path):
    with pytest.raises(DataError, match="found none"):
        dbn.load_demonstrations(tmp_path)
    with pytest.raises(DataError, match="not found"):
        dbn.load_demonstrations(tmp_path / "nope")


def test_corrupted_file_names_the_file(tmp_path):
    dbn.save_demonstrations(tmp_path, [make_demo(name="a"), make_demo(name="b")])
    (tmp_path / "b.npz").write_bytes(b"this is not a zip archive")
    with pytest.raises(DataError, match=r"b\.npz: not a readable NPZ"):
        dbn.load_demonstrations(tmp_path)
    truncated = (tmp_path / "a.npz").read_bytes()[:200]
    (tmp_path / "b.npz").write_bytes(truncated)
    with pytest.raises(DataError, match=r"b\.npz"):
        dbn.load_demonstrations(tmp_path)


def _rewrite(path: Path, **changes) -> None:
    with np.load(path, allow_pickle=False) as data:
        arrays = {k: data[k] for k in data.files}
    for key, value in changes.items():
        if value is None:
            del arrays[key]
        else:
            arrays[key] = value
    np.savez(path, **arrays)


def test_unknown_version_and_missing_field(tmp_path):
    path = make_demo(name="x").save(tmp_path / "x.npz")
    _rewrite(path, format_version=np.array(FORMAT_VERSION + 1))
    with pytest.raises(DataError, match=rf"x\.npz: format_version: expected {FORMAT_VERSION}"):
        Demonstration.load(path)
    path = make_demo(name="y").save(tmp_path / "y.npz")
    _rewrite(path, **{"objects/mug/position": None})
    with pytest.raises(DataError, match=r"y\.npz: missing field 'objects/mug/position'"):
        Demonstration.load(path)
    path = make_demo(name="z").save(tmp_path / "z.npz")
    _rewrite(path, grasp=np.full(20, 3.0))
    with pytest.raises(DataError, match=r"z\.npz: z: grasp: expected values in \[0, 1\]"):
        Demonstration.load(path)


def test_save_rejects_duplicate_or_unsafe_names(tmp_path):
    with pytest.raises(DataError, match="unique"):
        dbn.save_demonstrations(tmp_path, [make_demo(name="a"), make_demo(name="a")])
    with pytest.raises(DataError, match="file name"):
        dbn.save_demonstrations(tmp_path, [make_demo(name="../evil")])
    assert not list(tmp_path.iterdir())


# ----------------------------------------------------------------------------------------- pbdlib
def _rot(a: float) -> np.ndarray:
    return np.array([[np.cos(a), -np.sin(a)], [np.sin(a), np.cos(a)]])


def test_reach_target_loader_on_synthetic_files(tmp_path):
    for i, angle in enumerate([0.0, np.pi / 16 * 5]):
        T = 6 + i
        np.savez(tmp_path / f"demo_{i:02d}.npz", t=np.arange(T) * 0.05, x=np.arange(2 * T, dtype=float).reshape(T, 2),
                 start_origin=np.array([1.0, 2.0]), start_rotation=np.eye(2),
                 target_origin=np.array([-5.0, 7.0]), target_rotation=_rot(angle))
    (tmp_path / "README.md").write_text("not a demo")
    demos = pbdlib.load_reach_target(tmp_path)
    assert [d.name for d in demos] == ["demo_00", "demo_01"]
    d = demos[1]
    assert d.dim == 2 and set(d.objects) == {"start", "target"} and d.length == 7
    assert_allclose(d.objects["target"].orientation, np.full(7, np.pi / 16 * 5))
    assert_allclose(d.objects["target"].rotation_matrices()[3], _rot(np.pi / 16 * 5))
    assert_array_equal(d.objects["start"].position[-1], [1.0, 2.0])
    assert_array_equal(d.effector.position[2], [4.0, 5.0])


def test_reach_target_loader_errors(tmp_path):
    with pytest.raises(DataError, match="demo_\\*.npz, found none"):
        pbdlib.load_reach_target(tmp_path)
    np.savez(tmp_path / "demo_00.npz", t=np.arange(4.0), x=np.zeros((4, 2)), start_origin=np.zeros(2),
             start_rotation=np.eye(2), target_origin=np.zeros(2), target_rotation=np.diag([1.0, -1.0]))
    with pytest.raises(DataError, match=r"demo_00\.npz: target_rotation: expected a rotation matrix"):
        pbdlib.load_reach_target(tmp_path)
    np.savez(tmp_path / "demo_00.npz", t=np.arange(4.0), x=np.zeros((3, 2)))
    with pytest.raises(DataError, match=r"demo_00\.npz: x: expected a numeric array of shape \(4, 2\)"):
        pbdlib.load_reach_target(tmp_path)


def test_letters_loader_on_synthetic_files(tmp_path):
    t = np.linspace(0, 1.99, 200)
    for letter, n in [("A", 3), ("B", 2)]:
        pos = np.stack([np.c_[np.sin(t + k), np.cos(t * k)] for k in range(n)])
        np.savez(tmp_path / f"{letter}.npz", t=t, pos=pos)
    a = pbdlib.load_letters(tmp_path, letter="A")
    assert [d.name for d in a] == ["A_00", "A_01", "A_02"] and not a[0].objects
    assert_allclose(a[2].effector.position[0], [np.sin(2.0), 1.0])        # the protocol's start point
    assert_allclose(a[2].effector.position[-1], [np.sin(1.99 + 2), np.cos(1.99 * 2)])
    assert len(pbdlib.load_letters(tmp_path)) == 5
    assert [d.name for d in pbdlib.load_letters(tmp_path / "B.npz")] == ["B_00", "B_01"]
    with pytest.raises(DataError, match="asked for 'A'"):
        pbdlib.load_letters(tmp_path / "B.npz", letter="A")
    with pytest.raises(DataError, match=r"C\.npz: file not found"):
        pbdlib.load_letters(tmp_path, letter="C")


def test_real_pbdlib_data_loads(pbdlib_data):
    folder = pbdlib_data
    demos = pbdlib.load_reach_target(folder / "reach_target")
    assert len(demos) == 9
    for d in demos:
        with np.load(folder / "reach_target" / f"{d.name}.npz") as raw:
            assert_allclose(d.objects["target"].rotation_matrices()[0], raw["target_rotation"], atol=1e-12)
    letters = pbdlib.load_letters(folder / "letters", letter="A")
    assert len(letters) >= 10 and letters[0].length == 200
