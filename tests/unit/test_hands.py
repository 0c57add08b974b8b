"""Hand models: kinematics, closing motion, pads, fcl and point collision tests (panda, three_finger)."""

from __future__ import annotations

import fcl
import numpy as np
import pytest
import trimesh
from hypothesis import given, settings
from hypothesis import strategies as st

from shared.errors import InvalidInput, NotFound
from shared.geometry.pose import invert, make_pose, pos_rpy_to_pose, random_rotation
from shared.hands import Hand, list_hands, load_hand
from tests.unit.fcl_support import mesh_object


@pytest.fixture(scope="module")
def panda() -> Hand:
    return load_hand("panda")


@pytest.fixture(scope="module")
def three() -> Hand:
    return load_hand("three_finger")


def _box_object(extents, T=np.eye(4)) -> fcl.CollisionObject:
    return mesh_object(trimesh.creation.box(extents=extents), T)


def test_builtin_hands_are_listed_and_load():
    assert {"panda", "three_finger"} <= set(list_hands())
    assert load_hand("panda") is load_hand("panda")  # cached per file
    with pytest.raises(NotFound, match="known hands: .*panda.*three_finger"):
        load_hand("no_such_hand")
    with pytest.raises(NotFound, match="does not exist"):
        load_hand("missing/hand.yaml")


def test_panda_structure(panda):
    assert panda.num_fingers == 2
    assert panda.joint_names == ["panda_finger_joint1", "panda_finger_joint2"]
    assert panda.closing_joints == panda.joint_names
    assert panda.contact_links == ["panda_leftfinger", "panda_rightfinger"]
    assert [f.name for f in panda.fingers] == ["left", "right"]
    assert set(panda.link_meshes()) == {"panda_hand", "panda_leftfinger", "panda_rightfinger"}
    np.testing.assert_allclose(panda.open_config(), [0.04, 0.04])
    np.testing.assert_allclose(panda.closed_config(), [0.0, 0.0])
    np.testing.assert_allclose(panda.config_at([0.25, 1.0]), [0.03, 0.0])
    # Hand body extents as shipped by pybullet_data (about 0.063 x 0.204 x 0.092 m)
    np.testing.assert_allclose(panda.link_meshes()["panda_hand"].extents, [0.063, 0.204, 0.092], atol=2e-3)


def test_panda_pads_closed_touch_open_at_max_aperture(panda):
    assert panda.max_aperture == pytest.approx(0.08)
    for t, gap in ((0.0, 0.08), (0.5, 0.04), (1.0, 0.0)):
        left, right = panda.pads(panda.config_at(t))
        assert (right.center - left.center) @ left.normal == pytest.approx(gap, abs=1e-12)
        np.testing.assert_allclose(left.normal, -right.normal, atol=1e-12)
        # pads face each other across the GCP (closing along GCP Y), centred on the GCP origin
        np.testing.assert_allclose((left.center + right.center) / 2, 0.0, atol=1e-12)
        np.testing.assert_allclose(left.normal, [0, -1, 0], atol=1e-12)
    # the pad planes coincide with the finger meshes' inner faces: no mesh vertex on the gap side
    q = panda.open_config()
    poses = panda.link_poses_gcp(q)
    for pad, link in zip(panda.pads(q), ("panda_leftfinger", "panda_rightfinger"), strict=True):
        v = trimesh.transform_points(panda.link_meshes()[link].vertices, poses[link])
        assert np.min((v - pad.center) @ -pad.normal) >= -2e-4


def test_panda_fk_matches_pybullet_urdf(panda):
    """The YAML reproduces pybullet_data's panda.urdf finger kinematics."""
    import pybullet as p
    import pybullet_data

    client = p.connect(p.DIRECT)
    try:
        p.setAdditionalSearchPath(pybullet_data.getDataPath(), physicsClientId=client)
        robot = p.loadURDF("franka_panda/panda.urdf", useFixedBase=True, physicsClientId=client)
        names = {
            p.getJointInfo(robot, j, physicsClientId=client)[12].decode(): j
            for j in range(p.getNumJoints(robot, physicsClientId=client))
        }
        rng = np.random.default_rng(3)
        for _ in range(3):
            q = rng.uniform(0.0, 0.04, 2)
            p.resetJointState(robot, names["panda_leftfinger"], q[0], physicsClientId=client)
            p.resetJointState(robot, names["panda_rightfinger"], q[1], physicsClientId=client)

            def pose(link):
                s = p.getLinkState(robot, names[link], computeForwardKinematics=True, physicsClientId=client)
                R = np.array(p.getMatrixFromQuaternion(s[5])).reshape(3, 3)
                return make_pose(R, s[4])

            T_world_hand = pose("panda_hand")
            ours = panda.chain.link_transforms(q)
            for link in ("panda_leftfinger", "panda_rightfinger"):
                np.testing.assert_allclose(invert(T_world_hand) @ pose(link), ours[link], atol=1e-6)
    finally:
        p.disconnect(client)


@pytest.mark.parametrize("width, hits", [(0.05, False), (0.075, False), (0.085, True), (0.12, True)])
def test_box_between_the_pads(panda, width, hits):
    """A box centred on the GCP, `width` wide along the closing axis, collides iff wider than the aperture."""
    rng = np.random.default_rng(7)
    T_world_gcp = make_pose(random_rotation(rng), rng.normal(size=3))
    box = _box_object((0.015, width, 0.015), T_world_gcp)
    assert panda.collides(box, T_world_gcp) is hits
    assert (panda.colliding_links(box, T_world_gcp) == ["panda_leftfinger", "panda_rightfinger"]) is hits
    # the same box as a point set (surface samples) with the vectorised point test
    pts = trimesh.transform_points(
        trimesh.creation.box(extents=(0.015, width, 0.015)).sample(3000, seed=1), T_world_gcp
    )
    assert panda.collides_with_points(pts, 0.0, T_world_gcp) is hits
    # closed hand always squeezes it (no pad gap when closed)
    assert panda.collides(box, T_world_gcp, panda.closed_config())


def test_box_against_the_palm_and_link_filter(panda):
    T = np.eye(4)
    palm_box = _box_object((0.02, 0.02, 0.02), make_pose(np.eye(3), [0, 0, -0.035]))  # cuts the palm's top
    assert panda.collides(palm_box, T)
    assert panda.colliding_links(palm_box, T) == ["panda_hand"]
    assert not panda.collides(palm_box, T, links=panda.contact_links)
    assert not panda.collides(palm_box, make_pose(np.eye(3), [0, 0, 0.3]))
    # fcl meshes are surfaces: a box wholly inside the palm mesh does not cross it; the point test is solid
    buried = (0.01, 0.01, 0.01)
    inner = make_pose(np.eye(3), [0, 0, -0.07])
    assert not panda.collides(_box_object(buried, inner), T)
    corners = trimesh.transform_points(trimesh.creation.box(extents=buried).vertices, inner)
    assert panda.points_in_hand(corners, 0.0, T).all()
    with pytest.raises(InvalidInput, match="no links"):
        panda.collides(palm_box, T, links=["thumb"])
    objects = panda.collision_objects(T)
    assert [name for name, _ in objects] == ["panda_hand", "panda_leftfinger", "panda_rightfinger"]
    assert all(
        fcl.collide(o, palm_box, fcl.CollisionRequest(), fcl.CollisionResult()) == (name == "panda_hand")
        for name, o in objects
    )


@pytest.mark.parametrize("hand_name", ["panda", "three_finger"])
def test_points_inside_links_detected_outside_not(hand_name):
    hand = load_hand(hand_name)
    rng = np.random.default_rng(11)
    T_world_gcp = make_pose(random_rotation(rng), rng.normal(size=3) * 0.3)
    q = hand.config_at(0.3)
    poses = hand.link_poses(T_world_gcp, q)
    for link, mesh in hand.link_meshes().items():
        hull = mesh.convex_hull if hand_name == "panda" else mesh
        # points strictly inside: shrink vertices towards the centroid of each convex piece
        if hand_name == "panda":
            inner = hull.centroid + 0.9 * (hull.vertices - hull.centroid)
        else:
            inner = np.concatenate(
                [
                    (s.T_link_shape[:3, :3] @ (0.9 * s.mesh.vertices.T)).T + s.T_link_shape[:3, 3]
                    for s in hand.shapes
                    if s.link == link
                ]
            )
        inside = trimesh.transform_points(inner, poses[link])
        assert hand.points_in_hand(inside, 0.0, T_world_gcp, q).all(), link
        assert hand.collides_with_points(inside[:1], 0.0, T_world_gcp, q, links=[link])
    # random points around the hand, classified by their signed distance to each convex shape (hull)
    lo, hi = hand.mesh(T_world_gcp, q).bounds
    pts = rng.uniform(lo - 0.01, hi + 0.01, (1000, 3))
    shape_poses = T_world_gcp @ hand.shape_poses_gcp(q)
    depth = np.full(len(pts), -np.inf)  # > 0 inside some shape
    for shape, T in zip(hand.shapes, shape_poses, strict=True):
        hull = shape.mesh.convex_hull.copy()
        hull.apply_transform(T)
        depth = np.maximum(depth, trimesh.proximity.signed_distance(hull, pts))
    found = hand.points_in_hand(pts, 0.001, T_world_gcp, q)
    assert found[depth > 0.001].all()
    assert not found[depth < -0.0025].any()
    assert (depth > 0.001).sum() > 50 and (depth < -0.0025).sum() > 50
    assert not hand.collides_with_points(pts[depth < -0.0025], 0.001, T_world_gcp, q)
    assert not hand.collides_with_points(np.zeros((0, 3)), 0.01, T_world_gcp, q)


@pytest.mark.parametrize("hand_name", ["panda", "three_finger"])
def test_collides_and_collides_with_points_agree(hand_name):
    """Random spheres near the hand: fcl (exact meshes) vs the point test (hulls, inflated by the radius).

    The point test is conservative: whenever fcl finds a collision it must too, and where it reports one
    fcl finds it with 1.5 mm extra radius (hull gap + offset-plane corners).
    """
    hand = load_hand(hand_name)
    rng = np.random.default_rng(5)
    lo, hi = hand.mesh().bounds
    n, disagree = 400, 0
    for _ in range(n):
        T_world_gcp = make_pose(random_rotation(rng), rng.normal(size=3))
        q = hand.config_at(rng.uniform(0, 1, hand.num_fingers))
        centre_gcp = rng.uniform(lo - 0.01, hi + 0.01)
        r = float(rng.uniform(0.001, 0.01))
        centre = T_world_gcp[:3, :3] @ centre_gcp + T_world_gcp[:3, 3]
        sphere = fcl.CollisionObject(fcl.Sphere(r), fcl.Transform(centre))
        by_fcl = hand.collides(sphere, T_world_gcp, q)
        by_points = hand.collides_with_points(centre[None], r, T_world_gcp, q)
        if by_points and not by_fcl and hand.points_in_hand(centre[None], 0.0, T_world_gcp, q)[0]:
            continue  # centre inside a mesh link: fcl meshes are surfaces, the point test is solid
        if by_fcl != by_points:
            disagree += 1
            assert by_points and not by_fcl
            bigger = fcl.CollisionObject(fcl.Sphere(r + 0.0015), fcl.Transform(centre))
            assert hand.collides(bigger, T_world_gcp, q)
    assert disagree / n < 0.05


@pytest.mark.parametrize("hand_name", ["panda", "three_finger"])
def test_points_in_hand_batch_equals_single_point_tests(hand_name):
    """Large batches take the inside-voxel shortcut for mesh hulls; single points the plane test only."""
    three = load_hand(hand_name)
    rng = np.random.default_rng(9)
    T = pos_rpy_to_pose(np.array([0.1, -0.2, 0.3, 0.3, -0.2, 1.0]))
    preshape = {"f1_spread": 1.0} if hand_name == "three_finger" else None
    q = three.config_at(rng.uniform(0, 1, three.num_fingers), preshape=preshape)
    lo, hi = three.mesh(T, q).bounds
    pts = rng.uniform(lo, hi, (1500, 3))
    mask = three.points_in_hand(pts, 0.004, T, q)
    assert 0.1 < mask.mean() < 0.9
    singles = [three.collides_with_points(p[None], 0.004, T, q) for p in pts]
    np.testing.assert_array_equal(mask, singles)
    with pytest.raises(InvalidInput, match=r"shape \(n, 3\)"):
        three.points_in_hand(pts[:, :2], 0.0, T, q)
    with pytest.raises(InvalidInput, match="radius"):
        three.collides_with_points(pts, -1.0, T, q)


def test_three_finger_structure_and_coupling(three):
    assert three.num_fingers == 3
    assert len(three.closing_joints) == 6
    assert three.preshape_joints == ["f1_spread"]
    assert [f.rates for f in three.fingers] == [(1.0, pytest.approx(1 / 3))] * 3
    for t in np.linspace(0, 1, 11):
        q = dict(zip(three.joint_names, three.config_at(t), strict=True))
        for f in ("f1", "f2", "f3"):
            assert q[f"{f}_distal_joint"] == pytest.approx(q[f"{f}_proximal_joint"] / 3)
    closed = dict(zip(three.joint_names, three.closed_config(), strict=True))
    assert closed["f3_proximal_joint"] == pytest.approx(np.deg2rad(80))
    # per-finger closing fractions
    q = dict(zip(three.joint_names, three.config_at([0.0, 0.5, 1.0]), strict=True))
    assert q["f1_proximal_joint"] == 0.0 and q["f3_proximal_joint"] == pytest.approx(np.deg2rad(80))
    with pytest.raises(InvalidInput, match=r"\[0, 1\]"):
        three.config_at(1.5)
    with pytest.raises(InvalidInput, match="t needs"):
        three.config_at([0.1, 0.2])
    with pytest.raises(InvalidInput, match="must be numbers"):
        three.config_at("half")
    np.testing.assert_array_equal(three.config_at([0.3]), three.config_at(0.3))
    with pytest.raises(InvalidInput, match="outside"):
        three.config_at(0.0, preshape={"f1_spread": 4.0})
    with pytest.raises(InvalidInput, match="not a preshape joint"):
        three.config_at(0.0, preshape={"f3_proximal_joint": 0.1})
    # realistic size: phalanges 70 / 55 mm, palm 12 cm across
    meshes = three.link_meshes()
    assert meshes["f1_proximal"].extents[2] == pytest.approx(0.07)
    assert meshes["palm"].extents[0] == pytest.approx(0.12, abs=1e-3)


def _finger_normal(hand, q, link):
    return next(p.normal for p in hand.pads(q) if p.link == link)


def test_three_finger_spread(three):
    # spread 0: fingers 1 and 2 side by side, both opposing finger 3 along GCP X
    q0 = three.open_config()
    np.testing.assert_allclose(_finger_normal(three, q0, "f1_proximal"), [1, 0, 0], atol=1e-9)
    np.testing.assert_allclose(_finger_normal(three, q0, "f2_proximal"), [1, 0, 0], atol=1e-9)
    np.testing.assert_allclose(_finger_normal(three, q0, "f3_proximal"), [-1, 0, 0], atol=1e-9)
    # spread 90 deg: fingers 1 and 2 face each other, symmetric about the XZ plane
    q90 = three.open_config({"f1_spread": np.pi / 2})
    n1, n2 = _finger_normal(three, q90, "f1_proximal"), _finger_normal(three, q90, "f2_proximal")
    np.testing.assert_allclose(n1, [0, -1, 0], atol=1e-9)
    np.testing.assert_allclose(n2, [0, 1, 0], atol=1e-9)
    poses = three.link_poses_gcp(q90)
    mirror = np.diag([1.0, -1.0, 1.0])
    np.testing.assert_allclose(mirror @ poses["f1_distal"][:3, 3], poses["f2_distal"][:3, 3], atol=1e-12)
    # finger 3 does not spread
    np.testing.assert_allclose(poses["f3_distal"], three.link_poses_gcp(q0)["f3_distal"])


def test_three_finger_closes_onto_a_cylinder(three):
    """An upright cylinder at the GCP: open hand free, closed hand grips it, no finger hits it at t=0."""
    cyl = trimesh.creation.cylinder(radius=0.03, height=0.08, sections=32)
    obj = mesh_object(cyl)
    assert not three.collides(obj, np.eye(4))
    assert set(three.colliding_links(obj, np.eye(4), three.closed_config())) >= {"f1_proximal", "f3_proximal"}
    assert three.collides_with_points(cyl.sample(2000, seed=0), 0.0, np.eye(4), three.closed_config())


@settings(max_examples=30, deadline=None)
@given(q1=st.floats(0.0, 0.04), q2=st.floats(0.0, 0.04), t=st.tuples(*[st.floats(-2, 2)] * 3))
def test_panda_fk_is_rigid_and_pose_invariant(panda, q1, q2, t):
    q = np.array([q1, q2])
    left, right = panda.pads(q)
    assert left.center[1] == pytest.approx(q1) and right.center[1] == pytest.approx(-q2)
    T = make_pose(np.eye(3), t)
    world = panda.link_poses(T, q)
    for link, T_gcp_link in panda.link_poses_gcp(q).items():
        np.testing.assert_allclose(world[link], T @ T_gcp_link, atol=1e-12)
        np.testing.assert_allclose(world[link][:3, :3] @ world[link][:3, :3].T, np.eye(3), atol=1e-12)


def test_bad_configuration_is_rejected(panda):
    with pytest.raises(InvalidInput, match="q needs 2 values"):
        panda.link_poses(np.eye(4), [0.01])
    with pytest.raises(InvalidInput, match="finite"):
        panda.collides_with_points(np.zeros((1, 3)), 0.0, np.eye(4), [np.nan, 0.0])


def test_hand_pickles_and_is_thread_safe(panda):
    """Process pools get a working copy; threads checking different poses do not disturb each other."""
    import pickle
    from concurrent.futures import ThreadPoolExecutor

    copy = pickle.loads(pickle.dumps(panda))
    box = _box_object((0.015, 0.1, 0.015))
    assert copy.collides(box, np.eye(4)) and copy.name == "panda"
    rng = np.random.default_rng(4)
    poses = [make_pose(random_rotation(rng), rng.uniform(-0.12, 0.12, 3)) for _ in range(400)]
    expected = [panda.collides(box, T) for T in poses]
    assert 0 < sum(expected) < len(poses)
    with ThreadPoolExecutor(4) as pool:
        for _ in range(3):
            assert list(pool.map(lambda T: panda.collides(box, T), poses)) == expected
