"""dbnimit.sim: client isolation, robot loading, limit-respecting motion, grasping, distance
queries, camera geometry against rendered images, textured boxes, recording, bad inputs."""

from __future__ import annotations

import cv2
import numpy as np
import numpy.testing as npt
import pytest
from PIL import Image
from scipy import ndimage

import dbnimit.robots
from dbnimit import ConfigError, DbnimitError, RobotModelError, SceneError
from dbnimit.poses import invert_transform, pose_to_matrix
from dbnimit.sim import Camera, World, retime_path, save_video, trapezoidal_profile

# Zora with the gripper pointing straight down, the tool centre point at about (0.15, -0.33, 0.68).
Q_DOWN = np.array([0.0, 1.2, 0.0, 1.94, 0.0, 0.0])


@pytest.fixture(scope="module")
def zora():
    return dbnimit.robots.load("zora")


@pytest.fixture
def world(zora):
    with World(zora) as w:
        yield w


def _finite_differences(profile, dt):
    qd = np.diff(profile.q, axis=0) / dt
    qdd = np.diff(profile.q, n=2, axis=0) / dt**2
    return qd, qdd


# ----------------------------------------------------------------------------- lifecycle
def test_two_worlds_are_isolated_and_close_is_idempotent():
    a, b = World(robot=None), World(robot=None)
    assert a.client._client != b.client._client
    a.add_sphere("ball", 0.05, [0, 0, 1.0])
    with pytest.raises(SceneError, match="ball"):
        b.object_pose("ball")
    b.add_box("crate", [0.1, 0.1, 0.1], [0, 0, 0.1], mass=0.0)
    a.close()
    a.close()
    assert a.closed
    with pytest.raises(DbnimitError, match="closed"):
        a.object_pose("ball")
    b.step(10)
    npt.assert_allclose(b.object_pose("crate")[0], [0, 0, 0.1], atol=1e-9)
    assert b.render(Camera(width=32, height=24)).shape == (24, 32, 3)
    b.close()


def test_load_by_name_matches_the_chain_kinematics(zora):
    base = pose_to_matrix(np.array([0.3, -0.2, 0.05]), np.array([0.0, 0.0, np.sin(0.2), np.cos(0.2)]))
    with World("zora", base_pose=base) as w:
        assert w.chain.joint_names == zora.joint_names
        assert w.finger_joint_names == ["finger_left_joint", "finger_right_joint"]
        for q in (Q_DOWN, np.array([0.4, -0.3, 0.8, 0.2, -0.6, 1.0])):
            w.set_joint_positions(q)
            npt.assert_allclose(w.tip_pose(), base @ zora.fk(q), atol=1e-6)


def test_finger_open_end_is_found_from_the_geometry():
    with World("zora") as w:  # Zora's fingers close towards their upper limits
        npt.assert_allclose(w.gripper_positions(), [0.0, 0.0])
    with World("panda") as w:  # the Panda's open towards theirs
        npt.assert_allclose(w.gripper_positions(), [0.04, 0.04])
    override = {"finger_left_joint": (0.01, 0.03), "finger_right_joint": (0.01, 0.03)}
    with World("zora", gripper=override) as w:
        npt.assert_allclose(w.gripper_positions(), [0.01, 0.01])
    with pytest.raises(RobotModelError, match="thumb"):
        World("zora", gripper={"thumb": (0.0, 1.0)})


def test_joint_state_round_trip(world, zora):
    rng = np.random.default_rng(3)
    q = rng.uniform(zora.lower, zora.upper)
    world.set_joint_positions(q)
    npt.assert_allclose(world.joint_positions(), q, atol=1e-12)
    npt.assert_allclose(world.joint_velocities(), 0.0, atol=1e-12)
    world.step(60)  # the position controller holds the configuration against gravity
    npt.assert_allclose(world.joint_positions(), q, atol=2e-3)


# ----------------------------------------------------------------------------- motion
def test_trapezoidal_profile_respects_limits_and_is_time_optimal():
    vmax, amax, dt = np.array([1.0, 2.0, 0.5]), np.array([4.0, 3.0, 10.0]), 1.0 / 240.0
    q0, q1 = np.array([0.0, 1.0, -0.2]), np.array([2.0, 0.9, -0.21])
    profile = trapezoidal_profile(q0, q1, vmax, amax, dt)
    qd, qdd = _finite_differences(profile, dt)
    assert np.all(np.abs(qd) <= vmax + 1e-9)
    assert np.all(np.abs(qdd) <= amax + 1e-6)
    npt.assert_allclose(np.abs(profile.qd).max(axis=0)[0], vmax[0], rtol=1e-2)  # the slowest joint cruises
    npt.assert_array_equal(profile.q[0], q0)
    npt.assert_array_equal(profile.q[-1], q1)
    npt.assert_array_equal(profile.qd[-1], 0.0)
    # joint 0: 2 rad at 1 rad/s with 0.25 s ramps -> 2.25 s
    assert 2.25 - 1e-9 <= profile.duration <= 2.25 + dt
    short = trapezoidal_profile(q0, q0 + [0.01, 0, 0], vmax, amax, dt)  # triangular: 2 sqrt(d / a)
    assert 2 * np.sqrt(0.01 / 4.0) - 1e-9 <= short.duration <= 2 * np.sqrt(0.01 / 4.0) + dt


def test_retime_path_slows_a_too_fast_trajectory_to_the_limits():
    dt_wp, dt = 0.05, 1.0 / 240.0
    t = np.arange(41) * dt_wp
    waypoints = np.stack([np.sin(3 * t), 0.5 * np.cos(2 * t), 0.0 * t], axis=1)
    vmax, amax = np.array([0.8, 0.8, 1.0]), np.array([2.0, 2.0, 1.0])
    profile = retime_path(waypoints, dt_wp, vmax, amax, dt)
    qd, qdd = _finite_differences(profile, dt)
    assert np.all(np.abs(qd) <= vmax + 1e-9)
    assert np.all(np.abs(qdd) <= amax + 1e-6)
    assert profile.duration > t[-1] * 3.0 / 0.8 * 0.99  # |d/dt sin 3t| = 3 needs >= 3.75x slower
    npt.assert_allclose(profile.q[-1], waypoints[-1])
    # a slow enough trajectory keeps its own timing
    slow = retime_path(waypoints, 1.0, np.full(3, 10.0), np.full(3, 10.0), dt)
    npt.assert_allclose(slow.duration, t.size - 1, atol=dt)


def test_move_to_and_follow_reach_their_targets_within_limits(world, zora):
    profile = world.move_to(Q_DOWN)
    qd, qdd = _finite_differences(profile, world.timestep)
    assert np.all(np.abs(qd) <= zora.velocity_limits + 1e-9)
    assert np.all(np.abs(qdd) <= zora.acceleration_limits + 1e-6)
    npt.assert_allclose(world.joint_positions(), Q_DOWN, atol=2e-3)
    path = Q_DOWN + np.linspace(0.0, 1.0, 30)[:, None] * np.array([0.8, -0.3, 0.2, -0.2, 0.5, 1.0])
    followed = world.follow(path, dt=0.02)
    qd, qdd = _finite_differences(followed, world.timestep)
    assert np.all(np.abs(qd) <= zora.velocity_limits + 1e-9)
    assert np.all(np.abs(qdd) <= zora.acceleration_limits + 1e-6)
    npt.assert_allclose(world.joint_positions(), path[-1], atol=2e-3)


# ----------------------------------------------------------------------------- grasping
def _place_cube_between_fingers(world, half=0.015):
    world.set_joint_positions(Q_DOWN)
    centre = world.tip_pose()[:3, 3]
    # a thin static post (narrower than the cube, so the fingers pass beside it) holds the cube
    post = (centre[2] - half) / 2
    world.add_box("post", [0.008, 0.008, post], [centre[0], centre[1], post], mass=0.0)
    world.add_box("cube", [half, half, half], centre, mass=0.1)
    world.step(20)
    return centre


def test_grasp_carries_the_object_and_release_drops_it(world):
    _place_cube_between_fingers(world)
    assert world.grasp("cube")
    assert world.held_object == "cube"
    world_T_cube = lambda: pose_to_matrix(*world.object_pose("cube"))  # noqa: E731
    tip_T_cube = invert_transform(world.tip_pose()) @ world_T_cube()
    world.move_to(Q_DOWN + np.array([0.8, -0.3, 0.0, -0.2, 0.0, 0.5]))
    carried_to = world.object_pose("cube")[0]
    assert np.linalg.norm(carried_to - world.tip_pose()[:3, 3]) < 0.01
    npt.assert_allclose(invert_transform(world.tip_pose()) @ world_T_cube(), tip_T_cube, atol=2e-3)
    assert "cube" not in {body for _, body in world.collisions(include_objects=True)}
    assert world.release() == "cube"
    assert world.held_object is None
    world.step(240)
    dropped = world.object_pose("cube")[0]
    npt.assert_allclose(dropped[:2], carried_to[:2], atol=0.02)  # fell straight down ...
    npt.assert_allclose(dropped[2], 0.015, atol=2e-3)  # ... onto the floor


def test_the_carried_object_touching_an_obstacle_is_a_collision_of_the_run(world):
    """The simulator's log counts the held object's contacts with the obstacles (``no_contact: obstacles``), not only
    the robot's links: a sphere the cube passes through while the arm stays clear of it."""
    from dbnimit.execution.execute import _Logger

    centre = _place_cube_between_fingers(world)
    assert world.grasp("cube")
    world.add_sphere_obstacle(centre - [0.0, 0.0, 0.025], 0.006, name="ball")   # 4 mm under the cube's bottom
    log = _Logger(world, ["cube"], ["ball"], every=1)
    log.sample()
    assert ("cube", "ball") not in log.collisions and log.dist[-1] > 0.0
    # the ball moved up 2 mm into the cube's bottom face, 9 mm inside the fingers' reach on either side
    world.client.resetBasePositionAndOrientation(world._body("ball").body_id, centre - [0.0, 0.0, 0.019], [0, 0, 0, 1])
    log.sample()
    robot_links = {pair for pair in log.collisions if pair[0] != "cube"}
    assert ("cube", "ball") in log.collisions and not robot_links
    assert log.dist[-1] < 0.0


def test_grasp_with_nothing_between_the_fingers_fails_cleanly(world):
    world.set_joint_positions(Q_DOWN)
    world.add_sphere("far_ball", 0.02, [1.0, 1.0, 0.02])
    opened = world.gripper_positions()
    assert not world.grasp("far_ball")
    assert world.held_object is None
    npt.assert_allclose(world.gripper_positions(), opened, atol=1e-3)  # fingers opened again
    assert world.release() is None


# ----------------------------------------------------------------------------- queries
def test_closest_distance_and_collision(world):
    world.set_joint_positions(Q_DOWN)
    link6 = world.link_pose("link6")
    # link6's collision box is 0.1 x 0.05 x 0.03 centred 0.065 along its z: a ball 0.1 m along
    # its y axis from the box centre has 0.1 - 0.025 - radius of clearance
    centre = link6[:3, :3] @ np.array([0.0, 0.1, 0.065]) + link6[:3, 3]
    world.add_sphere_obstacle(centre, 0.02, name="ball")
    npt.assert_allclose(world.closest_distance("ball", link="link6"), 0.055, atol=1e-3)
    assert world.closest_distance("ball") <= world.closest_distance("ball", link="link6") + 1e-9
    assert world.link_distances("ball")["link6"] == pytest.approx(0.055, abs=1e-3)
    assert not world.in_collision()
    assert world.in_collision(margin=0.06)
    assert world.closest_distance("ball", link="link1", max_distance=0.01) == np.inf
    touching = link6[:3, :3] @ np.array([0.0, -0.03, 0.065]) + link6[:3, 3]
    world.add_box_obstacle(touching, [0.01, 0.01, 0.01], orientation=[0, 0, 0, 1], name="block")
    assert world.in_collision()
    assert ("link6", "block") in world.collisions()
    assert world.closest_distance("block", link="link6") < 0


def test_obstacle_list_and_table(world):
    class Sphere:  # the shape of dbnimit.Sphere / dbnimit.Box, without depending on them
        def __init__(self, center, radius):
            self.center, self.radius = center, radius

    class Box:
        def __init__(self, center, half_extents, orientation=None):
            self.center, self.half_extents, self.orientation = center, half_extents, orientation

    names = world.add_obstacles([Sphere([1.0, 1.0, 1.0], 0.1), Box([1.5, 0, 0.2], [0.1, 0.2, 0.2])])
    assert names == ["obstacle_0", "obstacle_1"]
    assert world.body_names["obstacle_1"] == "obstacle"
    top = world.add_table(position=[0.0, -0.6, 0.0], half_extents=[0.3, 0.2, 0.35])
    assert top == pytest.approx(0.7, abs=1e-6)
    mug = world.add_mug("mug", [0.0, -0.6, top])
    world.step(120)
    assert mug >= 0
    npt.assert_allclose(world.object_pose("mug")[0], [0.0, -0.6, top], atol=5e-3)
    # pybullet_data's table: top at 0.625 m
    with World(robot=None) as w:
        assert w.add_table() == pytest.approx(0.625, abs=2e-3)


# ----------------------------------------------------------------------------- camera
def test_look_at_puts_world_x_right_and_y_up_when_looking_down():
    cam = Camera.look_at(eye=[0, 0, 1.0], target=[0, 0, 0], up=[0, 1, 0], width=64, height=48)
    uv = cam.project(np.array([[0.0, 0.0, 0.0], [0.1, 0.0, 0.0], [0.0, 0.1, 0.0], [0.0, 0.0, 2.0]]))
    K = cam.intrinsics
    npt.assert_allclose(uv[0], K[:2, 2])
    assert uv[1, 0] > K[0, 2] and uv[2, 1] < K[1, 2]
    assert np.all(np.isnan(uv[3]))  # behind the camera
    npt.assert_allclose(K[1, 1], 24 / np.tan(np.radians(30)))


def test_intrinsics_agree_with_opencv_projection():
    cam = Camera.look_at(eye=[1.0, 0.4, 0.9], target=[0, 0, 0.2], width=320, height=240, fov=50)
    pts = np.random.default_rng(1).uniform(-0.3, 0.3, size=(10, 3))
    camera_T_world = invert_transform(cam.world_T_camera)
    rvec, _ = cv2.Rodrigues(camera_T_world[:3, :3])
    uv_cv, _ = cv2.projectPoints(pts, rvec, camera_T_world[:3, 3], cam.intrinsics, np.zeros(5))
    npt.assert_allclose(cam.project(pts), uv_cv.reshape(-1, 2), atol=1e-9)


def test_rendered_spheres_appear_where_the_intrinsics_project_them():
    cam = Camera.look_at(eye=[1.0, 0.3, 0.8], target=[0, 0, 0.2], width=320, height=240, fov=50)
    pts = np.array([[0.05, -0.1, 0.25], [-0.2, 0.15, 0.1], [0.0, 0.0, 0.2], [0.15, 0.2, 0.35]])
    with World(robot=None, floor=False) as w:
        for k, pt in enumerate(pts):
            w.add_sphere(f"s{k}", 0.01, pt, mass=0.0, rgba=(1, 0, 0, 1))
        rgb, depth = w.render(cam, depth=True)
    assert rgb.shape == (240, 320, 3) and rgb.dtype == np.uint8
    uv = cam.project(pts)
    for (u, v) in uv:
        r, g, b = rgb[int(round(v)), int(round(u))].astype(int)
        assert r > 100 and g < 40 and b < 40
    red = (rgb[:, :, 0] > 60) & (rgb[:, :, 1] < 40)
    labels, n = ndimage.label(red)
    assert n == len(pts)
    centroids = np.array(ndimage.center_of_mass(red, labels, range(1, n + 1)))[:, ::-1]
    nearest = np.array([centroids[np.argmin(np.linalg.norm(centroids - p, axis=1))] for p in uv])
    npt.assert_allclose(nearest, uv, atol=0.5)
    z_cam = (pts - cam.world_T_camera[:3, 3]) @ cam.world_T_camera[:3, 2]
    for (u, v), z in zip(uv, z_cam):
        assert depth[int(round(v)), int(round(u))] == pytest.approx(z - 0.01, abs=3e-3)


def test_textured_box_shows_the_whole_texture_upright_on_each_face():
    tex = np.zeros((64, 64, 3), np.uint8)
    tex[:32, 32:] = 255  # top-left black, top-right white,
    tex[32:, :32] = (255, 0, 0)  # bottom-left red, bottom-right blue
    tex[32:, 32:] = (0, 0, 255)
    expected = {(-1, 1): "black", (1, 1): "white", (-1, -1): "red", (1, -1): "blue"}

    def colour(px):
        r, g, b = (int(c) for c in px)
        if min(r, g, b) > 150:
            return "white"
        if max(r, g, b) < 50:
            return "black"
        return "red" if r > 120 and g < 60 and b < 60 else "blue" if b > 120 and r < 60 and g < 60 else "other"

    centre, half = np.array([0.0, 0.0, 0.1]), 0.1
    with World(robot=None) as w:
        w.add_textured_box("marker_box", [half] * 3, centre, tex)
        faces = {(0, 0, 1): (0, 1, 0), (1, 0, 0): (0, 0, 1), (0, -1, 0): (0, 0, 1)}
        for normal, up in faces.items():
            n, upv = np.array(normal, float), np.array(up, float)
            right = np.cross(-n, upv)
            face_centre = centre + half * n
            cam = Camera.look_at(eye=face_centre + 0.8 * n, target=face_centre, up=upv, width=160, height=120, fov=40)
            rgb = w.render(cam)
            for (du, dv), name in expected.items():
                u, v = cam.project(face_centre + 0.5 * half * (du * right + dv * upv))[0]
                assert colour(rgb[int(round(v)), int(round(u))]) == name, (normal, du, dv)
            # the texture reaches the face edges (a primitive box's texture would not)
            u, v = cam.project(face_centre + 0.95 * half * (right + upv))[0]
            assert colour(rgb[int(round(v)), int(round(u))]) == "white"


def test_record_frames_during_motion_and_save_gif(world, tmp_path):
    cam = Camera.look_at(eye=[1.5, -1.5, 1.5], target=[0, 0, 0.7], width=64, height=48)
    with world.record(cam, every=20) as recorder:
        world.step(100)
    world.step(40)  # not recorded any more
    assert len(recorder.frames) == 5
    assert recorder.frames[0].shape == (48, 64, 3)
    path = save_video(recorder.frames, tmp_path / "clip.gif", fps=10)
    with Image.open(path) as gif:
        assert gif.n_frames >= 1 and gif.size == (64, 48)
    with pytest.raises(ConfigError, match=r"\.gif or \.mp4"):
        save_video(recorder.frames, tmp_path / "clip.avi")
    with pytest.raises(ConfigError, match=r"frames\[1\]"):
        save_video([recorder.frames[0], np.zeros((10, 10, 3), np.uint8)], tmp_path / "bad.gif")


def test_mp4_beside_gif_decodes_to_the_recorded_frames(world, tmp_path):
    """The MP4 (H.264, lossy) read back by ffmpeg: same frame count and size, pixels within codec error."""
    import imageio.v2 as imageio

    cam = Camera.look_at(eye=[1.5, -1.5, 1.5], target=[0, 0, 0.7], width=64, height=48)
    with world.record(cam, every=10) as recorder:
        world.step(120)
    path = save_video(recorder.frames, tmp_path / "clip.mp4", fps=10)
    decoded = imageio.mimread(path)
    assert len(decoded) == len(recorder.frames) == 12
    assert decoded[0].shape == (48, 64, 3)
    error = np.mean([np.abs(d.astype(float) - f).mean() for d, f in zip(decoded, recorder.frames)])
    assert error < 6.0, error                          # mean absolute error per channel, of 255
    assert np.abs(decoded[0].astype(float) - recorder.frames[0][::-1]).mean() > error   # not trivially matching


# ----------------------------------------------------------------------------- bad inputs
def test_bad_inputs_raise_clear_dbnimit_errors(world, tmp_path):
    with pytest.raises(RobotModelError, match="no_such_robot"):
        World("no_such_robot")
    with pytest.raises(SceneError, match="'mug'"):
        world.object_pose("mug")
    with pytest.raises(SceneError, match="'mug'"):
        world.grasp("mug")
    world.add_sphere_obstacle([1, 1, 1], 0.1, name="rock")
    with pytest.raises(SceneError, match="obstacle, not a graspable"):
        world.grasp("rock")
    with pytest.raises(SceneError, match="already used"):
        world.add_box("rock", [0.1, 0.1, 0.1], [0, 0, 0])
    with pytest.raises(ConfigError, match="expected 6"):
        world.set_joint_positions([0.0, 0.0])
    with pytest.raises(ConfigError, match="joint2"):
        world.move_to([0.0, 4.0, 0.0, 0.0, 0.0, 0.0])
    with pytest.raises(ConfigError, match="q_traj"):
        world.follow(np.zeros((5, 3)), dt=0.1)
    with pytest.raises(SceneError, match="unknown robot link 'hand'"):
        world.link_pose("hand")
    with pytest.raises(ConfigError, match="half extents"):
        world.add_box("flat", [0.1, 0.0, 0.1], [0, 0, 0])
    with pytest.raises(ConfigError, match="pose"):
        world.add_box("odd", [0.1, 0.1, 0.1], "upstairs")
    with pytest.raises(ConfigError, match="texture_rgb_image"):
        world.add_textured_box("t", [0.1, 0.1, 0.1], [0, 0, 0], np.zeros((4, 4, 4)))
    with pytest.raises(ConfigError, match="fov"):
        Camera(fov=200)
    with pytest.raises(ConfigError, match="near/far"):
        Camera(near=1.0, far=0.5)
    with pytest.raises(ConfigError, match="camera"):
        world.render("front")
    with World(robot=None) as empty:
        with pytest.raises(SceneError, match="no robot"):
            empty.move_to(np.zeros(6))


def test_connecting_prints_nothing_on_the_process_stdout(capfd):
    from dbnimit.sim import World

    with World(robot="zora"):
        pass
    assert "argv[0]" not in capfd.readouterr().out      # the C client's connect message is silenced
