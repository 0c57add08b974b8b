"""AVPP: interval maths (property tests), exact vs iterative, and the Panda hand on rendered depth."""

from __future__ import annotations

import numpy as np
import pytest
import trimesh
from hypothesis import given, settings
from hypothesis import strategies as st

from shared.avpp import AvppConfig, avpp, depth_primitives, placed_hulls, shifted_pose
from shared.avpp.hulls import hull_halfspaces
from shared.avpp.shift import collides_at, hull_intervals, smallest_free_shift
from shared.errors import InvalidInput
from shared.geometry.camera import CameraIntrinsics
from shared.geometry.pose import make_pose, random_rotation
from shared.hands import load_hand
from shared.rendering.pybullet_renderer import PyBulletRenderer

CAM = CameraIntrinsics()


@settings(max_examples=200, deadline=None)
@given(st.lists(st.tuples(st.floats(-1, 1), st.floats(0, 0.5)), max_size=12))
def test_smallest_free_shift_is_the_first_gap(pairs):
    lo = np.array([a for a, _ in pairs], dtype=float)
    hi = lo + np.array([w for _, w in pairs], dtype=float)
    s = smallest_free_shift(lo, hi)
    assert s >= 0
    assert not np.any((lo < s) & (s < hi)), "the answer lies inside an interval"
    grid = np.linspace(0, s, 400, endpoint=False)[1:]
    for g in grid:  # every smaller shift is covered by some open interval (up to grid resolution)
        assert np.any((lo <= g + 1e-12) & (g - 1e-12 <= hi)) or s == 0


@settings(max_examples=60, deadline=None)
@given(st.integers(0, 10_000), st.sampled_from(["cube", "sphere"]))
def test_intervals_match_brute_force_on_a_box(seed, primitive):
    rng = np.random.default_rng(seed)
    box = trimesh.creation.box(extents=rng.uniform(0.02, 0.1, 3))
    box.apply_transform(make_pose(random_rotation(rng), rng.uniform(-0.05, 0.05, 3)))
    hull = hull_halfspaces(box.vertices)
    d = rng.standard_normal(3)
    d /= np.linalg.norm(d)
    pts = rng.uniform(-0.1, 0.1, (40, 3))
    half = rng.uniform(0, 0.004, 40)
    lo, hi = hull_intervals(hull, pts, half, d, primitive)
    s_exact = smallest_free_shift(lo, hi)
    assert not collides_at([hull], pts, half, d, s_exact + 1e-6, primitive)  # float32 intervals
    ss = np.linspace(0, max(s_exact, 1e-9), 60, endpoint=False)
    assert all(collides_at([hull], pts, half, d, s, primitive) for s in ss[1:]) or s_exact == 0
    if s_exact > 1e-6:
        assert collides_at([hull], pts, half, d, 0.0, primitive) or collides_at(
            [hull], pts, half, d, s_exact * 0.5, primitive
        )


@pytest.fixture(scope="module")
def panda():
    return load_hand("panda")


def _scene(seed: int, deeper: float = 0.06):
    """Depth points of a rendered capsule and a grasp approaching from the camera side, its GCP ``deeper``
    metres beyond the object's centre (so the palm reaches into the visible surface)."""
    rng = np.random.default_rng(seed)
    mesh = trimesh.creation.capsule(height=0.07, radius=0.025)
    T_cam_obj = make_pose(random_rotation(rng), [rng.uniform(-0.03, 0.03), rng.uniform(-0.03, 0.03), 0.42])
    depth = PyBulletRenderer(CAM).render(mesh, T_cam_obj)
    points, half = depth_primitives(depth, CAM)
    # approach roughly along the optical axis, tilted up to 40 degrees, random roll
    tilt = make_pose(random_rotation(rng) if seed % 3 == 0 else np.eye(3), np.zeros(3))[:3, :3]
    z = np.array([0.0, 0.0, 1.0]) + 0.8 * (tilt @ [1.0, 0.0, 0.0]) * (seed % 2)
    z /= np.linalg.norm(z)
    x = np.cross([0.0, 1.0, 0.0], z)
    x /= np.linalg.norm(x)
    R = np.stack([x, np.cross(z, x), z], axis=1)
    T_cam_gcp = make_pose(R, T_cam_obj[:3, 3] + deeper * z)
    return points, half, T_cam_gcp


@pytest.mark.parametrize("seed", range(6))
def test_exact_avpp_frees_the_open_hand(panda, seed):
    points, half, T = _scene(seed)
    res = avpp(panda, T, points, half_sizes=half, config=AvppConfig(method="exact"))
    assert res.method == "exact" and res.collision_free
    assert res.applied and res.shift_m > 0  # the GCP sits inside the object: it must back off
    np.testing.assert_allclose(res.T_cam_gcp, shifted_pose(T, res.shift_m))
    # independent check with the hands module's own point test (spheres of the smallest footprint)
    assert not panda.collides_with_points(points, float(half.min()), res.T_cam_gcp, panda.open_config())
    # minimal: one millimetre less collides with the primitives
    hulls = placed_hulls(panda, T)
    d = T[:3, 2]
    assert collides_at(hulls, points, half, d, res.shift_m - 1e-3)
    assert not collides_at(hulls, points, half, d, res.shift_m)


@pytest.mark.parametrize("seed", range(4))
def test_iterative_is_a_step_above_exact(panda, seed):
    points, half, T = _scene(seed)
    exact = avpp(panda, T, points, half_sizes=half, config=AvppConfig(method="exact"))
    for step in (0.002, 0.005):
        it = avpp(panda, T, points, half_sizes=half, config=AvppConfig(method="iterative", step=step))
        assert it.collision_free and it.applied
        assert it.shift_m == pytest.approx(it.iterations * step)
        assert exact.shift_m - 1e-9 <= it.shift_m
        hulls = placed_hulls(panda, T)
        assert collides_at(hulls, points, half, T[:3, 2], it.shift_m - step)


@pytest.mark.parametrize("seed", range(6))
def test_grasp_at_the_centre_agrees_with_the_hand_point_test(panda, seed):
    points, half, T = _scene(seed, deeper=0.0)
    res = avpp(panda, T, points, half_sizes=half)
    assert res.collision_free
    assert not panda.collides_with_points(points, float(half.min()), res.T_cam_gcp, panda.open_config())
    if not res.applied:  # our hulls are conservative: no collision for them means none for the hand
        assert not panda.collides_with_points(points, float(half.min()), T, panda.open_config())


def test_free_pose_is_left_alone(panda):
    points, half, T = _scene(1)
    far = shifted_pose(T, 0.3)
    for method in ("exact", "iterative"):
        res = avpp(panda, far, points, half_sizes=half, config=AvppConfig(method=method))
        assert not res.applied and res.shift_m == 0.0 and res.collision_free
        np.testing.assert_array_equal(res.T_cam_gcp, far)


def test_iterative_gives_up_at_max_shift(panda):
    points, half, T = _scene(2)
    cfg = AvppConfig(method="iterative", step=0.001, max_shift=0.002)
    res = avpp(panda, T, points, half_sizes=half, config=cfg)
    assert res.applied and not res.collision_free and res.shift_m <= 0.002 + 1e-12


def test_bad_config_rejected():
    for kwargs in ({"method": "magic"}, {"step": 0.0}, {"step": float("nan")}, {"primitive": "cone"}):
        with pytest.raises(InvalidInput):
            AvppConfig(**kwargs)
