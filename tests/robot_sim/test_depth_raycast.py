"""The ray-cast depth renderer: exact geometry, its two paths, the physics' shapes, the GL reference.

The GL reference (pybullet's EGL renderer of the visual shapes) and the ray
caster (the collision shapes) must give the same frame pixel for pixel within
the noise model, robot included: the scenes below have NAO's legs, feet and
hands in view, and pixels with no return, beyond 3.5 m and nearer than 0.5 m.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pybullet as pb
import pytest
from numpy.lib.stride_tricks import sliding_window_view

from protocol.scenario import load_scenario, parse_scenario
from robot_sim import convex_scene as cs
from robot_sim import depth_raycast as rc
from robot_sim import model
from robot_sim.bullet_shapes import BulletShapes, UnsupportedShapeError
from robot_sim.camera import (
    BASELINE,
    FAR,
    NEAR,
    CameraPose,
    Intrinsics,
    XtionCamera,
    prepare_rendering,
    projection_matrix,
    renderer_for,
    view_matrix,
)
from robot_sim.estimator import LegOdometry, matrix_quaternion
from robot_sim.render_worker import MirrorWorld, RenderRequest
from robot_sim.world import build_world

SCENARIOS = Path(__file__).resolve().parents[2] / "config" / "scenarios"
K = Intrinsics.xtion("qvga")
LEVEL = np.array([0.0, 0.0, 0.0, 1.0])


def _cast(scene, k=K, backend="jit", near=NEAR, far=FAR):
    return rc.cast_depth(scene, k.width, k.height, k.fx, k.fy, k.cx, k.cy, near, far, backend)


def _sigma(z):
    return 0.0012 + 0.0019 * (z - 0.4) ** 2  # axial noise of the model [m]


def _ray(k, u, v):
    return np.array([(u - k.cx) / k.fx, (v - k.cy) / k.fy, 1.0])


# -- exact geometry, in the optical frame ---------------------------------------------------


def test_box_face_sphere_and_half_space_depths_are_exact():
    wall = cs.box([1.0, 1.0, 0.1], None, [0.0, 0.0, 2.1])  # front face at z = 2.0
    ball = cs.sphere([0.3, 0.2, 1.0], 0.1)
    floor = cs.half_space([0.0, -1.0, 0.0], 0.5)  # y >= 0.5 inside: a floor 0.5 m below
    z = _cast(cs.concatenate([wall, ball, floor]))
    u, v = round(K.cx + 0.5), round(K.cy + 0.5)
    assert z[v, u] == pytest.approx(2.0, abs=1e-12)
    # the ball's nearest point along the ray through its centre's pixel
    uc, vc = K.fx * 0.3 + K.cx, K.fy * 0.2 + K.cy
    ui, vi = round(uc), round(vc)
    d = _ray(K, ui, vi)
    centre = np.array([0.3, 0.2, 1.0])
    b = d @ centre
    t = (b - math.sqrt(b * b - (d @ d) * (centre @ centre - 0.01))) / (d @ d)
    assert z[vi, ui] == pytest.approx(t, abs=1e-12)
    # the wall hides everything behind it; pixels below the wall's edge see the floor
    bottom = K.height - 1
    d = _ray(K, u, bottom)
    expected_floor = 0.5 / d[1]
    assert z[bottom, u] == pytest.approx(min(2.0, expected_floor), abs=1e-12)


def test_near_far_and_the_lens_mount():
    too_far = cs.box([5.0, 5.0, 0.1], None, [0.0, 0.0, FAR + 0.5])
    assert np.isinf(_cast(too_far)).all()
    # the camera's own housing holds the lens, and the head it sits on reaches within 5 cm:
    # neither is drawn, what is behind them is seen
    wall = cs.box([2.0, 2.0, 0.1], None, [0.0, 0.0, 1.1])  # front face at z = 1.0
    housing = cs.box([0.09, 0.025, 0.0175], None, [0.0, 0.0, 0.0])
    head = cs.sphere([0.0, 0.085, -0.02], 0.06)  # 2.5 cm below the lens, in the lower view
    z = _cast(cs.concatenate([wall, housing, head]))
    np.testing.assert_allclose(z, 1.0, atol=1e-12)
    # a ball 6 cm away is drawn; one farther than 5 cm but partly nearer than the near plane
    # would be clipped where rays enter it before NEAR
    ball = cs.sphere([0.0, 0.0, 0.09], 0.03)
    z = _cast(cs.concatenate([wall, ball]))
    assert z[round(K.cy), round(K.cx)] == pytest.approx(0.06, abs=1e-6)
    assert (z >= NEAR).all()


def _random_scene(rng):
    solids = [cs.half_space([0.0, -1.0, 0.0], 0.6)]  # a floor 0.6 m below the camera
    for _ in range(6):
        axis = rng.normal(size=3)
        angle = rng.uniform(0, math.pi)
        rot = _axis_angle(axis / np.linalg.norm(axis), angle)
        solids.append(cs.box(rng.uniform(0.05, 0.4, 3), rot, rng.uniform([-1, -1, 0.3],
                                                                         [1, 1, 3])))
    for _ in range(3):
        solids.append(cs.sphere(rng.uniform([-1, -1, 0.2], [1, 1, 3]), rng.uniform(0.05, 0.3)))
    points = rng.normal(size=(40, 3)) * [0.2, 0.1, 0.15] + [0.2, -0.3, 1.2]
    solids.append(cs.convex_hull(points))
    return cs.concatenate(solids)


def _axis_angle(axis, angle):
    k = np.array([[0, -axis[2], axis[1]], [axis[2], 0, -axis[0]], [-axis[1], axis[0], 0]])
    return np.eye(3) + math.sin(angle) * k + (1 - math.cos(angle)) * k @ k


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_jit_and_numpy_paths_render_the_same_image(seed):
    scene = _random_scene(np.random.default_rng(seed))
    jit = _cast(scene, backend="jit")
    ref = _cast(scene, backend="numpy")
    assert np.isfinite(jit).mean() > 0.5 and np.isinf(jit).any()
    np.testing.assert_array_equal(np.isfinite(jit), np.isfinite(ref))
    np.testing.assert_allclose(jit[np.isfinite(jit)], ref[np.isfinite(ref)], rtol=0, atol=1e-12)


def test_convex_hull_of_a_cube_is_its_six_faces():
    cube = np.array([[x, y, z] for x in (0, 1) for y in (0, 1) for z in (0, 1)], dtype=float)
    hull = cs.convex_hull(cube)
    assert hull.polytope_count == 1 and len(hull.plane_offsets) == 6
    z = _cast(hull.transformed(np.eye(3), [-0.5, -0.5, 2.0]))
    assert z[round(K.cy), round(K.cx)] == pytest.approx(2.0, abs=1e-12)


def test_image_rectangles_bound_what_is_seen():
    scene = _random_scene(np.random.default_rng(4))
    polys, spheres = rc.image_rectangles(scene, K.width, K.height, K.fx, K.fy, K.cx, K.cy,
                                         NEAR, FAR)
    assert (polys[:, 0] <= polys[:, 1]).sum() > 4  # most solids are in view
    # each solid alone is seen only inside its rectangle
    for k in range(1, scene.polytope_count):
        a, b = scene.plane_starts[k], scene.plane_starts[k + 1]
        va, vb = scene.vertex_starts[k], scene.vertex_starts[k + 1]
        alone = cs.polytope(scene.plane_normals[a:b], scene.plane_offsets[a:b],
                            scene.vertices[va:vb])
        _assert_within(np.isfinite(_cast(alone, backend="numpy")), polys[k])
    for i, (centre, radius) in enumerate(zip(scene.sphere_centers, scene.sphere_radii,
                                             strict=True)):
        _assert_within(np.isfinite(_cast(cs.sphere(centre, radius), backend="numpy")),
                       spheres[i])


def _assert_within(seen, rect):
    u0, u1, v0, v1 = rect
    v, u = np.nonzero(seen)
    if u0 > u1:  # an empty rectangle: a solid out of view
        assert len(u) == 0
    else:
        assert len(u) > 0
        assert u0 <= u.min() and u.max() <= u1 and v0 <= v.min() and v.max() <= v1


# -- the collision shapes of a pybullet client ----------------------------------------------


def _client_with_primitives():
    client = pb.connect(pb.DIRECT)
    shapes = [
        (pb.GEOM_BOX, {"halfExtents": [0.2, 0.1, 0.15]}, [1.2, 0.3, 0.3], [0.3, 0.2, 0.4]),
        (pb.GEOM_SPHERE, {"radius": 0.12}, [1.0, -0.3, 0.2], [0, 0, 0]),
        (pb.GEOM_CYLINDER, {"radius": 0.08, "height": 0.3}, [1.6, -0.1, 0.3], [0.5, 0.3, 0]),
        (pb.GEOM_CAPSULE, {"radius": 0.06, "height": 0.25}, [1.4, 0.45, 0.2], [1.2, 0, 0.4]),
    ]
    for geometry, kwargs, position, euler in shapes:
        collision = pb.createCollisionShape(geometry, physicsClientId=client, **kwargs)
        pb.createMultiBody(0.0, collision, -1, position, pb.getQuaternionFromEuler(euler),
                           physicsClientId=client)
    vertices = [[x, y, z] for x in (-0.1, 0.1) for y in (-0.05, 0.08) for z in (-0.04, 0.04)]
    mesh = pb.createCollisionShape(pb.GEOM_MESH, vertices=vertices,
                                   collisionFramePosition=[0.05, 0.0, 0.0],
                                   collisionFrameOrientation=pb.getQuaternionFromEuler([0, 0, .5]),
                                   physicsClientId=client)
    pb.createMultiBody(1.0, mesh, -1, [0.9, 0.05, 0.5], pb.getQuaternionFromEuler([0.2, 0, 0]),
                       baseInertialFramePosition=[0.02, 0.0, 0.0], physicsClientId=client)
    plane = pb.createCollisionShape(pb.GEOM_PLANE, physicsClientId=client)
    pb.createMultiBody(0.0, plane, -1, [0, 0, 0], physicsClientId=client)
    return client


def _ray_test_depths(client, pose, k, step):
    """Z-depth of every ``step``-th pixel by pybullet's own ray test (its collision shapes)."""
    vs, us = np.mgrid[0:k.height:step, 0:k.width:step]
    directions = np.stack([(us - k.cx) / k.fx, (vs - k.cy) / k.fy, np.ones_like(us, float)], -1)
    world = directions.reshape(-1, 3) @ pose.rotation.T
    starts = pose.position + NEAR * world
    ends = pose.position + FAR * world
    hits = pb.rayTestBatch(starts.tolist(), ends.tolist(), physicsClientId=client)
    depth = np.full(len(hits), np.inf)
    for i, hit in enumerate(hits):
        if hit[0] >= 0:
            depth[i] = NEAR + hit[2] * (FAR - NEAR)  # z-depth: the rays have z = 1 steps
    return vs, us, depth.reshape(vs.shape)


def test_scene_is_the_physics_collision_shapes():
    """Every pixel ray the ray caster casts hits what pybullet's own ray test hits."""
    client = _client_with_primitives()
    try:
        pose = CameraPose.looking([0.0, 0.0, 0.55], yaw=0.0, pitch_down=math.radians(15))
        k = Intrinsics.xtion("qvga")
        scene = BulletShapes(client).world_scene()
        z = _cast(scene.transformed(pose.rotation.T, -pose.rotation.T @ pose.position), k)
        vs, us, truth = _ray_test_depths(client, pose, k, step=4)
        ours = z[vs, us]
        both = np.isfinite(ours) & np.isfinite(truth)
        assert (np.isfinite(ours) == np.isfinite(truth)).mean() > 0.995
        # bullet keeps a collision margin of up to a few mm around hulls and implicit shapes
        assert np.percentile(np.abs(ours[both] - truth[both]), 99) < 0.004
        assert (truth[both] < 1.0).sum() > 300  # the solids (not just the floor) are in view
    finally:
        pb.disconnect(physicsClientId=client)


def test_scene_follows_the_links_as_they_move():
    scenario = load_scenario(SCENARIOS / "flat-10-steps.toml")
    world = MirrorWorld(scenario, XtionCamera(resolution="qvga", noise=False))
    try:
        request = _request(scenario, model.STAND_POSTURE.copy())
        world.pose_robot(request)
        shapes = BulletShapes(world.client)
        before = shapes.world_scene()
        q = model.STAND_POSTURE.copy()
        q[model.joint_index("LShoulderPitch")] -= 1.0
        world.pose_robot(_request(scenario, q))
        after = shapes.world_scene()
        moved = np.abs(after.vertices - before.vertices).max(axis=1) > 1e-3
        assert 0 < moved.sum() < len(moved) // 4  # the left arm's shapes, nothing else
    finally:
        world.close()


def test_a_height_field_is_refused_with_its_body_named():
    client = pb.connect(pb.DIRECT)
    try:
        field = pb.createCollisionShape(pb.GEOM_HEIGHTFIELD, meshScale=[0.1, 0.1, 1.0],
                                        heightfieldData=[0.0] * 16, numHeightfieldRows=4,
                                        numHeightfieldColumns=4, physicsClientId=client)
        body = pb.createMultiBody(0.0, field, -1, [0, 0, 0], physicsClientId=client)
        with pytest.raises(UnsupportedShapeError, match=f"body {body} link -1") as err:
            BulletShapes(client).world_scene()
        assert err.value.body == body
    finally:
        pb.disconnect(physicsClientId=client)


# -- against the GL reference ---------------------------------------------------------------


def _request(scenario, q, lift_left=False):
    """Where NAO stands (kinematics), for the mirror world and its camera."""
    odometry = LegOdometry.at_start(scenario)
    stand = {"left": 25.0, "right": 25.0}
    odometry.update(model.STAND_POSTURE, LEVEL, stand)
    forces = {"left": 0.0, "right": 50.0} if lift_left else stand
    odometry.update(model.STAND_POSTURE, LEVEL, forces)  # support on the right foot
    camera = odometry.update(q, LEVEL, forces)
    return RenderRequest(frame_id=0, base_position=odometry.torso.position,
                         base_quaternion=matrix_quaternion(odometry.torso.rotation), q=q,
                         camera_position=camera.position, camera_rotation=camera.rotation)


def _neighbourhood(image, radius):
    pad = np.pad(image, radius, mode="edge")
    return sliding_window_view(pad, (2 * radius + 1, 2 * radius + 1))


def _agrees(ours, reference, tolerance, radius):
    """Pixels whose value is within tolerance of the reference's within ``radius`` pixels."""
    window = _neighbourhood(reference, radius)
    both_none = np.isinf(ours)[..., None, None] & np.isinf(window)
    with np.errstate(invalid="ignore"):  # inf - inf: both none, counted above
        close = np.abs(ours[..., None, None] - window) <= tolerance[..., None, None]
    return (both_none | close).any(axis=(-1, -2))


def _robot_pixels(client, body, pose, k):
    _, _, _, _, seg = pb.getCameraImage(
        k.width, k.height, view_matrix(pose), projection_matrix(k),
        renderer=renderer_for(client), flags=pb.ER_SEGMENTATION_MASK_OBJECT_AND_LINKINDEX,
        physicsClientId=client)
    seg = np.reshape(np.asarray(seg), (k.height, k.width))
    links = np.where((seg & 0xFFFFFF) == body, (seg >> 24) - 1, -2)
    names = {i: pb.getJointInfo(body, i, physicsClientId=client)[12].decode()
             for i in range(pb.getNumJoints(body, physicsClientId=client))}
    return {name: links == i for i, name in names.items() if (links == i).any()}


CASES = {
    # head down: thighs, shins, feet and hands in view, all nearer than 0.6 m
    "head-down": ("stair-climbing-unknown", {"HeadPitch": 0.5}, False),
    # left foot lifted forward (swing), head down
    "swing": ("stair-climbing-unknown", {"HeadPitch": 0.45, "LHipPitch": -0.7,
                                         "LKneePitch": 1.2, "LAnklePitch": -0.4}, True),
    # head up, turned: the horizon (no return) and floor beyond 3.5 m
    "horizon": ("obstacle-avoidance", {"HeadPitch": -0.65, "HeadYaw": 0.5}, False),
}
BOX_LINKS = ("l_ankle", "r_ankle", "l_wrist", "r_wrist")  # feet and hands: boxes
CYLINDER_LINKS = ("LThigh", "RThigh", "LTibia", "RTibia", "LBicep", "RBicep", "LForeArm",
                  "RForeArm")


@pytest.mark.parametrize("case", sorted(CASES))
def test_raycast_matches_the_gl_reference_pixel_for_pixel(case):
    """Same pixels, same depths within one sigma of the noise model, same invalid pixels.

    Exceptions, bounded: NAO's head sphere reaches within 5 cm of the lens, across
    the near plane, and the GL draws it as a coarse polyhedron, so which pixels
    still see it differs (left out, under 8 % of the image); the GL draws the
    visual cylinders of thighs, shins and arms as its own coarse mesh where the
    physics (and the ray caster) has a 32-sided hull (compared within 3 sigma,
    and up to 2 pixels on their silhouettes).
    """
    name, joints, lift_left = CASES[case]
    scenario = load_scenario(SCENARIOS / f"{name}.toml")
    gl = XtionCamera(renderer="egl", seed=7)
    ours = XtionCamera(renderer="raycast", seed=7)
    k = ours.intrinsics
    world = MirrorWorld(scenario, gl)
    try:
        q = model.STAND_POSTURE.copy()
        for joint, value in joints.items():
            q[model.joint_index(joint)] = value
        request = _request(scenario, q, lift_left)
        world.pose_robot(request)
        pose = CameraPose(request.camera_position, request.camera_rotation)
        if renderer_for(world.client) != pb.ER_BULLET_HARDWARE_OPENGL:
            pytest.skip("pybullet's EGL renderer did not load here")
        z_gl = gl.render_true_depth(world.client, pose)
        z = ours.render_true_depth(world.client, pose)
        links = _robot_pixels(world.client, world.body, pose, k)

        head = (_neighbourhood((np.minimum(z, z_gl) < 0.1).astype(np.uint8), 2)
                .max(axis=(-1, -2)) > 0)
        assert head.mean() < 0.08
        rest = ~head
        robot = np.zeros_like(rest)
        boxes = np.zeros_like(rest)
        cylinders = np.zeros_like(rest)
        for link, pixels in links.items():
            robot |= pixels
            boxes |= pixels if link in BOX_LINKS else False
            cylinders |= pixels if link in CYLINDER_LINKS else False

        sigma = _sigma(np.where(np.isfinite(z_gl), z_gl, 1.0))
        same = _agrees(z, z_gl, sigma, radius=0)
        terrain = rest & ~robot
        assert same[terrain].mean() > 0.999
        assert (_agrees(z, z_gl, sigma, 2) & _agrees(z_gl, z, sigma, 2))[terrain].all()
        if case != "horizon":  # NAO's legs, feet and hands are seen, and agree
            for link in ("LThigh", "RThigh", "LTibia", "l_ankle", "r_ankle", "l_wrist"):
                assert links.get(link, np.zeros(1)).sum() > 300, f"{link} not in view"
            assert same[boxes & rest].mean() > 0.995
            legs = cylinders & rest
            assert (_agrees(z, z_gl, 3 * sigma, 0))[legs].mean() > 0.9
            assert (_agrees(z, z_gl, 3 * sigma, 2) & _agrees(z_gl, z, 3 * sigma, 2))[
                legs].mean() > 0.98

        # the Xtion readings, same seed: the same values up to a disparity step
        quant = np.where(np.isfinite(z_gl), z_gl, 0.0) ** 2 / (8 * k.fx * BASELINE)
        diff = np.abs(ours.measure(z).astype(np.int64) - gl.measure(z_gl).astype(np.int64))
        assert (diff <= 1000 * (sigma + quant) + 1)[rest & ~cylinders].mean() > 0.999
        # and the same invalid pixels (noise-free: a pixel reads its own depth)
        ideal, ideal_gl = (XtionCamera(noise=False).measure(d) for d in (z, z_gl))
        invalid = {"no return": np.isinf(z), "beyond 3.5 m": np.isfinite(z) & (z > 3.5),
                   "nearer than 0.5 m": z < 0.5}
        for kind, pixels in invalid.items():
            assert (ideal[pixels] == 0).all(), kind
        # (NAO's feet stand right at 0.5 m: away from the range limits by a sigma)
        decided = rest & ~cylinders & (np.abs(z_gl - 0.5) > sigma) & (np.abs(z_gl - 3.5) > sigma)
        assert ((ideal == 0) == (ideal_gl == 0))[decided].mean() > 0.999
        counts = {kind: int(pixels[rest].sum()) for kind, pixels in invalid.items()}
        if case == "horizon":
            assert counts["no return"] > 5000 and counts["beyond 3.5 m"] > 5000, counts
        else:
            assert counts["nearer than 0.5 m"] > 5000, counts  # NAO's own body
    finally:
        world.close()


def test_camera_renderers_are_selectable_and_checked():
    scenario = parse_scenario({"name": "t", "robot": {"start": [0.0, 0.0, 0.0]},
                               "goal": {"position": [1.0, 0.0]}, "map": {"source": "depth"},
                               "patch": [{"center": [0.8, 0.0], "size": [0.4, 0.4],
                                          "height": 0.1}]})
    pose = CameraPose.looking([0.0, 0.0, 0.6], 0.0, math.radians(40))
    frames = {}
    for renderer in ("raycast", "gl", "tiny"):
        camera = XtionCamera(resolution="qvga", renderer=renderer, noise=False)
        client = pb.connect(pb.DIRECT)
        try:
            prepare_rendering(client, camera.egl_wanted)
            build_world(client, scenario)
            frames[renderer] = camera.capture(client, pose).depth_mm.astype(int)
        finally:
            pb.disconnect(physicsClientId=client)
    for renderer in ("gl", "tiny"):
        diff = np.abs(frames["raycast"] - frames[renderer])
        assert np.median(diff) <= 2 and (diff < 10).mean() > 0.99
    with pytest.raises(ValueError, match="renderer must be one of"):
        XtionCamera(renderer="opengl")
    with pytest.raises(ValueError, match="backend must be one of"):
        XtionCamera(backend="cuda")


@pytest.mark.parametrize("seed", [4, 5])
def test_rectangles_of_both_paths_are_the_same(seed):
    scene = _random_scene(np.random.default_rng(seed))
    # and a box reaching behind the camera, cut by the near plane
    scene = cs.concatenate([scene, cs.box([0.05, 0.05, 0.3], None, [0.15, 0.1, 0.3])])
    args = (K.width, K.height, K.fx, K.fy, K.cx, K.cy, NEAR, FAR)
    polys, spheres = rc.image_rectangles(scene, *args)
    jit_polys = np.empty_like(polys)
    jit_spheres = np.empty_like(spheres)
    rc._rectangles_jit(scene.vertices, scene.vertex_starts, scene.plane_starts,
                       scene.sphere_centers, scene.sphere_radii, cs.CUBE_CORNERS, *args, jit_polys,
                       jit_spheres)
    np.testing.assert_array_equal(jit_polys, polys)
    np.testing.assert_array_equal(jit_spheres, spheres)
    u0, u1, v0, v1 = polys[-1]
    assert 0 < u1 - u0 < K.width - 1 and v0 <= v1  # cut, not the whole image


def test_the_camera_does_not_see_the_head_it_sits_on():
    """NAO's head sphere reaches 2.5 cm below the lens: the GL draws slivers of it, we none."""
    scenario = load_scenario(SCENARIOS / "stair-climbing-unknown.toml")
    camera = XtionCamera(resolution="qvga", noise=False)
    world = MirrorWorld(scenario, camera)
    try:
        request = _request(scenario, model.STAND_POSTURE.copy())
        world.pose_robot(request)
        pose = CameraPose(request.camera_position, request.camera_rotation)
        z = camera.render_true_depth(world.client, pose)
        assert (z > 0.2).all()  # hands are the nearest thing (0.25 m); no head within 0.1 m
        frame = camera.measure(z)
        assert (frame > 0).mean() > 0.85  # floor and steps all over the view
    finally:
        world.close()
