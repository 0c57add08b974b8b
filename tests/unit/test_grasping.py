"""Closing, contacts, evaluation, planners, cache and robustness on generated meshes."""

from __future__ import annotations

import json

import numpy as np
import pytest
import trimesh

from shared.errors import InvalidInput, MeshError, NotFound
from shared.geometry.pose import make_pose, rotation_angle_between
from shared.grasping.config import EvalConfig
from shared.grasping.evaluate import evaluate_grasp
from shared.grasping.planners import get_planner
from shared.grasping.robustness import robust_force_closure
from shared.hands import load_hand
from shared.objects.model import ObjectModel, mass_properties

FAST = EvalConfig(ows_samples=30)


def _model(mesh: trimesh.Trimesh, name: str, watertight: bool = True) -> ObjectModel:
    return ObjectModel(
        id=name,
        name=name,
        source="test",
        split="test",
        mesh=mesh,
        mass=mass_properties(mesh),
        watertight=watertight,
    )


@pytest.fixture(scope="module")
def panda():
    return load_hand("panda")


@pytest.fixture(scope="module")
def box():
    return _model(trimesh.creation.box((0.05, 0.05, 0.1)), "box")


@pytest.fixture(scope="module")
def sphere():
    return _model(trimesh.creation.icosphere(2, 0.03), "sphere")


TOP_DOWN = make_pose(np.diag([1.0, -1.0, -1.0]), [0.0, 0.0, 0.05])  # approach -z, fingers close along y


def test_parallel_jaw_on_box_faces_gives_patches_and_force_closure(panda, box):
    ev = evaluate_grasp(box, panda, TOP_DOWN, FAST, normalize=False)
    assert ev.valid and ev.force_closure and ev.quality > 0
    # each pad touches a whole face: 4 patch corners per pad, on y = +-0.025 with normals +-y
    assert len(ev.contacts) == 8
    np.testing.assert_allclose(np.abs(ev.contacts.points[:, 1]), 0.025, atol=2e-4)
    np.testing.assert_allclose(np.abs(ev.contacts.normals[:, 1]), 1.0, atol=1e-9)
    assert set(ev.contacts.links) == {"panda_leftfinger", "panda_rightfinger"}
    assert ev.torque_scale_name == "1/max_radius"
    assert ev.torque_scale == pytest.approx(1 / box.mass.max_radius)
    # the fingers stop where the faces are: 40 mm open per finger, 25 mm to the face (the finger mesh
    # pokes 0.13 mm past its pad plane)
    assert ev.t == pytest.approx([(0.04 - 0.025) / 0.04] * 2, abs=5e-3)


def test_point_contacts_need_soft_fingers(panda, box):
    point = EvalConfig(max_patch_points=1, ows_samples=30)
    assert not evaluate_grasp(box, panda, TOP_DOWN, point, normalize=False).force_closure
    soft = EvalConfig(max_patch_points=1, soft_gamma=0.005, ows_samples=30)
    assert evaluate_grasp(box, panda, TOP_DOWN, soft, normalize=False).force_closure


def test_colliding_open_hand_is_invalid(panda):
    big = _model(trimesh.creation.box((0.2, 0.2, 0.2)), "big")
    ev = evaluate_grasp(big, panda, make_pose(np.diag([1.0, -1.0, -1.0]), [0, 0, 0.05]), FAST)
    assert not ev.valid and not ev.force_closure and ev.quality == 0.0 and len(ev.contacts) == 0


def test_contacts_lie_on_the_surface_in_the_object_frame(panda):
    shifted = trimesh.creation.icosphere(2, 0.03)
    shifted.apply_translation([0.3, -0.2, 0.1])
    obj = _model(shifted, "shifted")
    T = make_pose(np.diag([1.0, -1.0, -1.0]), [0.3, -0.2, 0.1])
    ev = evaluate_grasp(obj, panda, T, FAST, normalize=False)
    assert ev.force_closure
    _, dist, _ = trimesh.proximity.closest_point(shifted, ev.contacts.points)
    assert dist.max() < 1e-6
    radial = ev.contacts.points - [0.3, -0.2, 0.1]
    assert np.all(np.sum(radial * ev.contacts.normals, axis=1) > 0)  # outward


def _assert_spread(grasps, position=0.005, angle=np.deg2rad(10)):
    P = np.stack([g.pose for g in grasps])
    for i in range(len(P)):
        d = np.linalg.norm(P[:, :3, 3] - P[i, :3, 3], axis=1)
        a = rotation_angle_between(P[:, :3, :3], P[i, :3, :3])
        dup = (d < position) & (a < angle)
        dup[i] = False
        assert not dup.any()


@pytest.mark.parametrize("planner", ["approach", "antipodal"])
def test_planner_grasps_reevaluate_as_force_closure(panda, sphere, planner):
    cfg = {"evaluation": FAST.model_dump()}
    result = get_planner(planner, cfg).run(sphere, panda, 12, np.random.default_rng(1))
    assert len(result.grasps) == 12 and result.attempts >= 12
    for g in result.grasps:
        assert g.force_closure and g.quality > 0 and 0 < g.quality_normalized
        assert g.meta["planner"] == planner and g.meta["torque_scale_name"] == "1/max_radius"
        again = evaluate_grasp(sphere, panda, g.pose, FAST, normalize=False)
        assert again.force_closure and again.quality == pytest.approx(g.quality, rel=1e-6)
    _assert_spread(result.grasps)


def test_approach_planner_with_three_finger_hand(sphere):
    hand = load_hand("three_finger")
    big = _model(trimesh.creation.icosphere(2, 0.045), "ball")
    result = get_planner("approach", {"evaluation": FAST.model_dump()}).run(
        big, hand, 3, np.random.default_rng(0)
    )
    assert len(result.grasps) == 3
    for g in result.grasps:
        assert evaluate_grasp(big, hand, g.pose, FAST, normalize=False).force_closure


def test_same_seed_same_grasps(panda, sphere):
    cfg = {"evaluation": FAST.model_dump()}
    a = get_planner("antipodal", cfg).plan(sphere, panda, 4, np.random.default_rng(5))
    b = get_planner("antipodal", cfg).plan(sphere, panda, 4, np.random.default_rng(5))
    np.testing.assert_allclose(np.stack([g.pose for g in a]), np.stack([g.pose for g in b]))


def test_bad_input_gives_clear_errors(panda, sphere):
    with pytest.raises(InvalidInput, match="positive"):
        get_planner("approach").plan(sphere, panda, 0, np.random.default_rng(0))
    with pytest.raises(InvalidInput):
        get_planner("approach").plan(sphere, panda, -3, np.random.default_rng(0))
    opened = trimesh.creation.box((0.05, 0.05, 0.05))
    opened.update_faces(np.arange(len(opened.faces)) > 1)
    with pytest.raises(MeshError, match="watertight"):
        get_planner("approach").plan(
            _model(opened, "open", watertight=False), panda, 5, np.random.default_rng(0)
        )
    with pytest.raises(NotFound, match="unknown hand"):
        load_hand("no_such_hand")
    with pytest.raises(NotFound, match="unknown planner"):
        get_planner("nope")
    with pytest.raises(InvalidInput, match="config"):
        get_planner("approach", {"max_depth": -1})
    with pytest.raises(InvalidInput, match="parallel-jaw"):
        get_planner("antipodal").plan(sphere, load_hand("three_finger"), 2, np.random.default_rng(0))
    with pytest.raises(InvalidInput):
        evaluate_grasp(sphere, panda, np.ones((4, 4)))


def test_planned_grasps_are_cached(panda, sphere, monkeypatch):
    from shared.grasping import cache
    from shared.home import subdir

    cfg = {"evaluation": FAST.model_dump()}
    first = cache.planned_grasps(sphere, panda, "antipodal", 5, seed=2, config=cfg)
    files = list(subdir("cache", "grasps").glob("*.json"))
    assert len(files) == 1
    data = json.loads(files[0].read_text())
    assert data["object"] == "sphere" and data["hand"] == "panda" and len(data["grasps"]) == 5

    def boom(*a, **k):
        raise AssertionError("planned again")

    monkeypatch.setattr(cache, "get_planner", boom)
    again = cache.planned_grasps(sphere, panda, "antipodal", 5, seed=2, config=cfg)
    np.testing.assert_allclose(
        np.stack([g.pose for g in again]), np.stack([g.pose for g in first]), atol=1e-8
    )
    with pytest.raises(AssertionError, match="planned again"):
        cache.planned_grasps(sphere, panda, "antipodal", 5, seed=3, config=cfg)


def test_robust_force_closure(panda, sphere):
    T = make_pose(np.diag([1.0, -1.0, -1.0]), [0.0, 0.0, 0.0])
    exact = robust_force_closure(
        sphere,
        panda,
        T,
        n=5,
        sigma_position=0.0,
        sigma_rotation=0.0,
        rng=np.random.default_rng(0),
        config=FAST,
    )
    assert exact.fraction_fc == 1.0 and exact.fraction_valid == 1.0 and exact.mean_quality > 0
    noisy = robust_force_closure(sphere, panda, T, n=30, rng=np.random.default_rng(0), config=FAST)
    assert 0.0 < noisy.fraction_fc <= noisy.fraction_valid <= 1.0
    assert noisy.mean_quality <= noisy.mean_quality_fc
    far = robust_force_closure(
        sphere, panda, T, n=10, sigma_position=0.3, rng=np.random.default_rng(0), config=FAST
    )
    assert far.fraction_fc < 0.5
    fast = robust_force_closure(
        sphere, panda, T, n=30, rng=np.random.default_rng(0), config=FAST, quality=False
    )
    assert fast.fraction_fc == noisy.fraction_fc and fast.fraction_valid == noisy.fraction_valid
    assert np.isnan(fast.mean_quality)
    with pytest.raises(InvalidInput):
        robust_force_closure(sphere, panda, T, n=0, rng=np.random.default_rng(0))
    with pytest.raises(InvalidInput):
        robust_force_closure(sphere, panda, T, n=3)


def test_ycb_object_plans_force_closure_grasps(panda, ycb_dir):
    from shared.objects.mesh_import import import_mesh

    obj = import_mesh(ycb_dir / "005_tomato_soup_can.obj")
    grasps = get_planner("antipodal", {"evaluation": FAST.model_dump()}).plan(
        obj, panda, 5, np.random.default_rng(0)
    )
    assert len(grasps) == 5
    assert all(evaluate_grasp(obj, panda, g.pose, FAST, normalize=False).force_closure for g in grasps)


def test_ray_casts_match_trimesh():
    from shared.grasping.raycast import cast_rays, mesh_query, points_in_box_frame

    mesh = trimesh.creation.icosphere(3, 0.05)
    rng = np.random.default_rng(0)
    origins = rng.uniform(-0.08, 0.08, (200, 3))
    dirs = rng.standard_normal((200, 3))
    dirs /= np.linalg.norm(dirs, axis=1, keepdims=True)
    q = mesh_query(mesh)
    dist, face = cast_rays(q, origins, dirs, 1.0, facing="any")
    loc, ray, tri = mesh.ray.intersects_location(origins, dirs, multiple_hits=True)
    for i in range(200):
        hits = np.linalg.norm(loc[ray == i] - origins[i], axis=1)
        if hits.size:
            assert dist[i] == pytest.approx(hits.min(), abs=1e-9)
        else:
            assert not np.isfinite(dist[i]) and face[i] == -1
    T = make_pose(np.eye(3), [0.0, 0.0, 0.04])
    idx, local = points_in_box_frame(q, T, np.array([-0.02, -0.02, -0.01]), np.array([0.02, 0.02, 0.01]))
    v = mesh.vertices - [0, 0, 0.04]
    expected = np.flatnonzero(np.all((v >= [-0.02, -0.02, -0.01]) & (v <= [0.02, 0.02, 0.01]), axis=1))
    assert sorted(idx.tolist()) == expected.tolist()


def test_three_finger_distal_links_keep_closing_after_proximal_contact():
    from shared.grasping.closing import close_hand

    hand = load_hand("three_finger")
    ball = _model(trimesh.creation.icosphere(3, 0.045), "ball45")
    closing = close_hand(ball, hand, np.eye(4), FAST)  # ball centred on the GCP: proximal links touch first
    assert closing.valid and closing.touching.all()
    coupled = hand.config_at(closing.t)
    distal = [hand.joint_names.index(f"f{i}_distal_joint") for i in (1, 2, 3)]
    assert np.all(closing.q[distal] > coupled[distal] + 0.1)  # the distal joints went on closing
    obj_co = ball.collision_object()
    assert not hand.collides(obj_co, np.eye(4), closing.q)
    ev = evaluate_grasp(ball, hand, np.eye(4), FAST, normalize=False)
    assert ev.force_closure and len({link[:2] for link in ev.contacts.links}) == 3


def test_antipodal_planner_stops_on_an_object_wider_than_the_opening(panda):
    wide = _model(trimesh.creation.icosphere(2, 0.06), "wide")  # 12 cm ball, the Panda opens 8 cm
    cfg = {"evaluation": FAST.model_dump(), "max_attempts_per_grasp": 5, "batch": 16}
    result = get_planner("antipodal", cfg).run(wide, panda, 4, np.random.default_rng(0))
    assert result.grasps == [] and result.attempts == 20
