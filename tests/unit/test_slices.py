"""Part grasps on depth slices: rims of open vessels, objects narrower than the opening, slice-mode scores."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy import ndimage

from shared.geometry.camera import CameraIntrinsics
from shared.hands import load_hand
from shared.policies.antipodal import SilhouetteConfig, SilhouetteScorer
from shared.policies.ranking import RankingConfig, best_part_grasp
from shared.policies.slices import (
    SliceConfig,
    clamp_index,
    outline_pixels,
    slice_grasps,
    slice_outline,
    wall_grasps,
)

CAMERA = CameraIntrinsics()


def _radius_px(z: float, metres: float) -> float:
    return metres * CAMERA.fx / z


def _vessel_from_above(z_rim: float, outer_m: float, wall_m: float, floor_below_m: float) -> np.ndarray:
    """Depth (200, 200) m of an open vessel seen from above: the rim (an annulus) at ``z_rim``, the floor
    ``floor_below_m`` deeper inside it, nothing around it."""
    v, u = np.mgrid[0:200, 0:200]
    r = np.hypot(u - CAMERA.cx, v - CAMERA.cy)
    outer, inner = _radius_px(z_rim, outer_m), _radius_px(z_rim, outer_m - wall_m)
    depth = np.zeros((200, 200), np.float32)
    depth[r <= inner] = z_rim + floor_below_m
    depth[(r > inner) & (r <= outer)] = z_rim
    return depth


def _disc(z: float, radius_m: float) -> np.ndarray:
    v, u = np.mgrid[0:200, 0:200]
    r = np.hypot(u - CAMERA.cx, v - CAMERA.cy)
    return np.where(r <= _radius_px(z, radius_m), z, 0.0).astype(np.float32)


def test_grasps_of_a_wide_bowl_sit_on_its_rim_and_close_radially():
    depth = _vessel_from_above(0.4, 0.06, 0.006, 0.06)
    poses = slice_grasps(depth, CAMERA)
    assert len(poses) > 20
    centre = poses[:, :3, 3]
    radial = np.hypot(centre[:, 0], centre[:, 1])
    assert np.all(np.abs(radial - 0.057) < 0.004)  # the wall's middle, 57 mm from the axis
    direction = centre[:, :2] / radial[:, None]
    assert np.all(np.abs(np.einsum("ni,ni->n", poses[:, :2, 1], direction)) > 0.95)  # jaws close radially
    np.testing.assert_allclose(poses[:, :3, 2], np.tile([0, 0, 1.0], (len(poses), 1)))
    assert np.all(poses[:, 2, 3] > 0.4)  # below the rim's top


def test_a_solid_disc_wider_than_the_opening_has_no_part_grasp_and_a_narrow_one_is_crossed():
    assert len(slice_grasps(_disc(0.4, 0.06), CAMERA)) == 0
    poses = slice_grasps(_disc(0.4, 0.025), CAMERA)
    assert len(poses) > 10
    np.testing.assert_allclose(poses[:, :2, 3], 0.0, atol=0.003)  # across the centre of the disc
    assert len(slice_grasps(np.zeros((200, 200), np.float32), CAMERA)) == 0


@given(st.floats(0.35, 0.5), st.floats(0.045, 0.07), st.floats(0.006, 0.008))  # walls of 2.9 px or more
@settings(max_examples=10, deadline=None)
def test_rim_grasps_score_finite_in_slice_mode_only(z, outer, wall):
    depth = _vessel_from_above(z, outer, wall, 0.05)
    poses = slice_grasps(depth, CAMERA)
    assert len(poses)
    sliced = SilhouetteScorer(CAMERA, SilhouetteConfig(slice_tip_m=0.009)).score(depth, poses)
    whole = SilhouetteScorer(CAMERA).score(depth, poses)
    assert np.isfinite(sliced).mean() > 0.5
    assert not np.isfinite(whole).any()  # the whole vessel is wider than the opening


def test_slice_mode_scores_as_the_whole_object_when_the_slice_holds_all_of_it():
    depth = _disc(0.4, 0.025)
    poses = slice_grasps(depth, CAMERA)
    poses = poses[poses[:, 2, 3] == poses[0, 2, 3]]  # one depth: a batch's sampling follows its deepest pose
    sliced = SilhouetteScorer(CAMERA, SilhouetteConfig(slice_tip_m=0.009)).score(depth, poses)
    whole = SilhouetteScorer(CAMERA).score(depth, poses)
    np.testing.assert_array_equal(sliced, whole)


def test_slice_outline_normals_point_out_of_the_mask():
    mask = _disc(0.4, 0.03) > 0
    normals = slice_outline(mask, 2.0)
    v, u = 100, 100 + int(_radius_px(0.4, 0.03))  # the disc's right edge
    assert normals[v, u] @ np.array([1.0, 0.0]) > 0.95


def test_best_part_grasp_of_a_bowl_is_free_after_avpp():
    panda = load_hand("panda")
    depth = _vessel_from_above(0.4, 0.06, 0.006, 0.06)
    T = best_part_grasp(depth, panda, CAMERA, SliceConfig())
    assert T is not None
    assert abs(np.hypot(*T[:2, 3]) - 0.057) < 0.004
    assert best_part_grasp(_disc(0.4, 0.06), panda, CAMERA) is None


def test_unknown_fallbacks_are_refused():
    from shared.errors import InvalidInput

    with pytest.raises(InvalidInput, match="fallback"):
        RankingConfig(fallbacks=("faces", "magic"))


def test_policy_spec_reads_fallbacks_and_slice_mode_from_a_record():
    from training.quality.policy import PolicySpec

    spec = PolicySpec.from_record({"policy": {"fallbacks": ["faces", "parts"], "face_below": 5.0,
                                              "robust_copies": 0, "slice_tip_m": None, "depths_m": [0.0]}})
    ranking = spec.ranking()
    assert ranking.fallbacks == ("faces", "parts") and ranking.grid.depths_m == (0.0,)
    assert PolicySpec.from_record({}).ranking().fallbacks == ("faces",)  # records made before parts
    with pytest.raises(Exception, match="fallback"):
        PolicySpec.from_record({"policy": {"fallbacks": ["nope"]}}).ranking()


class _Constant:
    def __init__(self, value: float):
        self.value = value

    def score(self, depth, poses):
        return np.full(len(poses), self.value)


def test_part_below_lets_a_part_grasp_replace_a_middling_ranked_choice():
    from shared.policies.ranking import RankedPolicy

    config = RankingConfig(face_below=5.0, fallbacks=("faces", "parts"), part_below=12.0)
    assert config.below("parts") == 12.0 and config.below("faces") == 5.0
    assert RankingConfig(face_below=5.0).below("parts") == 5.0
    panda = load_hand("panda")
    depth = _vessel_from_above(0.4, 0.06, 0.006, 0.06)
    middling = RankedPolicy(_Constant(8.0), panda, CAMERA, config=config).choose(depth)
    assert middling.seed == -2 and abs(np.hypot(*middling.T[:2, 3]) - 0.057) < 0.004
    kept = RankedPolicy(_Constant(8.0), panda, CAMERA,
                        config=RankingConfig(face_below=5.0, fallbacks=("faces", "parts"))).choose(depth)
    assert kept.seed == 0
    confident = RankedPolicy(_Constant(20.0), panda, CAMERA, config=config).choose(depth)
    assert confident.seed == 0


def _raycast_depth(mesh) -> np.ndarray:
    """Depth (200, 200) m of ``mesh`` (camera frame) seen by ``CAMERA``: z of the nearest hit per pixel."""
    v, u = np.mgrid[0:200, 0:200]
    rays = np.stack([(u - CAMERA.cx) / CAMERA.fx, (v - CAMERA.cy) / CAMERA.fy, np.ones(u.shape)], axis=-1)
    rays = rays.reshape(-1, 3) / np.linalg.norm(rays.reshape(-1, 3), axis=1, keepdims=True)
    hits, index, _ = mesh.ray.intersects_location(np.zeros_like(rays), rays, multiple_hits=False)
    depth = np.zeros(200 * 200)
    depth[index] = hits[:, 2]
    return depth.reshape(200, 200).astype(np.float32)


def test_wall_grasps_close_along_the_normal_of_a_thin_wall_seen_at_an_angle():
    import trimesh

    from shared.policies.slices import jaws_in_free_space, wall_grasps

    wall = trimesh.creation.box((0.1, 0.004, 0.06))  # thin along y, tall along z
    tilt = np.deg2rad(45.0)
    turn = trimesh.transformations.rotation_matrix(-np.pi / 2 + tilt, (1.0, 0.0, 0.0))
    wall.apply_transform(turn)
    wall.apply_translation((0.0, 0.0, 0.45))
    normal = turn[:3, :3] @ [0.0, 1.0, 0.0]  # of its large faces, 45 degrees from the viewing ray
    depth = _raycast_depth(wall)
    poses, tilts = wall_grasps(depth, CAMERA)
    assert len(poses) > 5
    across = np.degrees(np.arccos(np.abs(poses[:, :3, 1] @ normal)))
    assert np.median(across) < 10.0  # the jaws close along the wall's normal
    assert np.all(np.abs(tilts - 45.0) < 15.0)
    assert jaws_in_free_space(poses, depth, CAMERA).any()
    assert len(wall_grasps(np.zeros((200, 200), np.float32), CAMERA)[0]) == 0


def test_jaws_in_free_space_rejects_a_jaw_behind_the_visible_surface():
    from shared.geometry.pose import make_pose
    from shared.policies.slices import jaws_in_free_space

    depth = _disc(0.4, 0.06)
    T = make_pose(np.eye(3), np.array([0.0, 0.0, 0.38]))  # jaws 4 cm either side, tips at 0.389 m: in front
    deep = make_pose(np.eye(3), np.array([0.0, 0.0, 0.42]))  # tips behind the disc's face
    aside = make_pose(np.eye(3), np.array([0.15, 0.0, 0.42]))  # beside the disc: nothing there
    assert jaws_in_free_space(np.stack([T, deep, aside]), depth, CAMERA).tolist() == [True, False, True]


def test_part_grasp_robust_choice_reduces_to_the_score_when_copies_cannot_separate():
    panda = load_hand("panda")
    depth = _vessel_from_above(0.4, 0.06, 0.006, 0.06)
    plain = best_part_grasp(depth, panda, CAMERA)
    still = best_part_grasp(depth, panda, CAMERA, copies=np.tile(np.eye(4), (5, 1, 1)))  # copies = itself
    far = np.tile(np.eye(4), (5, 1, 1))
    far[:, 0, 3] = 0.5  # half a metre aside: no copy scores
    lost = best_part_grasp(depth, panda, CAMERA, copies=far)
    assert plain is not None and np.array_equal(still, plain) and np.array_equal(lost, plain)


def test_part_candidates_join_the_ranking_and_can_win():
    from shared.policies.ranking import RankedPolicy

    class _PreferRim:  # scores a pose by how near its GCP is to the rim's middle (57 mm from the axis)
        def score(self, depth, poses):
            return 20.0 - 1000.0 * np.abs(np.hypot(poses[:, 0, 3], poses[:, 1, 3]) - 0.057)

    panda = load_hand("panda")
    depth = _vessel_from_above(0.4, 0.06, 0.006, 0.06)
    plain = RankedPolicy(_PreferRim(), panda, CAMERA, config=RankingConfig(top_k=6))
    joined = RankedPolicy(_PreferRim(), panda, CAMERA, config=RankingConfig(top_k=6, part_candidates=8))
    a, b = plain.choose(depth), joined.choose(depth)
    assert b.num_candidates == a.num_candidates + 8
    assert a.seed == 0 and b.seed == -2 and b.score > a.score


def test_wall_fallback_answers_with_a_tilted_grasp_or_not_at_all():
    import trimesh

    from shared.policies.ranking import RankedPolicy

    wall = trimesh.creation.box((0.1, 0.004, 0.06))
    wall.apply_transform(trimesh.transformations.rotation_matrix(-np.pi / 4, (1.0, 0.0, 0.0)))
    wall.apply_translation((0.0, 0.0, 0.45))
    depth = _raycast_depth(wall)
    panda = load_hand("panda")
    config = RankingConfig(face_below=5.0, fallbacks=("walls",))
    policy = RankedPolicy(_Constant(0.0), panda, CAMERA, config=config)
    choice = policy.choose(depth)
    assert choice.seed == -3 and choice.T[2, 2] < 0.9  # a tilted approach
    assert policy.choose(_disc(0.4, 0.06)).seed == 0  # a flat disc has no wall: the ranked choice stays


def test_policy_spec_passes_its_options_to_the_ranking():
    from shared.policies.faces import FaceConfig
    from training.quality.policy import PolicySpec

    spec = PolicySpec(fallbacks=("faces", "parts", "walls"), face_max_extent_m=0.07, face_balance_margin=1.2,
                      part_contact_offset_m=0.01, part_robust_copies=4, part_candidates=3, part_below=9.0,
                      face_thin_inward_m=0.012, face_reach_m=0.035, face_on_face=True)
    r = spec.ranking()
    assert r.fallbacks == ("faces", "parts", "walls") and r.faces.max_extent_m == 0.07
    assert r.faces.thin_inward_m == 0.012 and r.faces.reach_m == 0.035 and r.faces.on_face
    assert r.faces.balance_margin == 1.2 and r.parts.contact_offset_m == 0.01
    assert (r.part_robust_copies, r.part_candidates, r.part_below) == (4, 3, 9.0)
    assert PolicySpec().ranking().faces == FaceConfig() and PolicySpec().ranking().parts == SliceConfig()


@given(st.integers(0, 2**32 - 1), st.integers(1, 4), st.floats(0.0, 0.02))
@settings(max_examples=30, deadline=None)
def test_part_and_wall_grasps_are_rigid_finite_poses_on_any_blobs(seed, blobs, noise):
    from shared.geometry.pose import not_rigid
    rng = np.random.default_rng(seed)
    depth = np.zeros((200, 200), np.float32)
    for _ in range(blobs):  # boxes of random size, depth and slope, some touching the image border
        u0, v0 = rng.integers(0, 190, 2)
        u1, v1 = u0 + rng.integers(1, 120), v0 + rng.integers(1, 120)
        v, u = np.mgrid[v0:min(v1, 200), u0:min(u1, 200)]
        depth[v0:v1, u0:u1] = rng.uniform(0.3, 0.9) + rng.uniform(-0.003, 0.003) * (u - u0)
    depth = np.where(depth > 0, depth + rng.normal(0.0, noise, depth.shape), 0.0).astype(np.float32)
    depth[depth < 0] = 0.0
    deep = SliceConfig(wall_gcp_depths_m=(0.012, 0.05, 0.1))
    walls, deep_walls = wall_grasps(depth, CAMERA)[0], wall_grasps(depth, CAMERA, deep)[0]
    for poses in (slice_grasps(depth, CAMERA), walls, deep_walls):
        assert poses.ndim == 3 and poses.shape[1:] == (4, 4)
        assert not not_rigid(poses).any()
    T = best_part_grasp(depth, load_hand("panda"), CAMERA)
    assert T is None or not not_rigid(T)
    # the wall grasps' normals, made on the object's box, are the whole image's wherever defined
    from shared.policies.faces import depth_normals, object_depth_normals

    X, n, ok = depth_normals(depth, CAMERA)
    Xo, no, oko = object_depth_normals(depth, CAMERA)
    np.testing.assert_array_equal(oko, ok)
    np.testing.assert_array_equal(Xo[ok], X[ok])
    np.testing.assert_array_equal(no[ok], n[ok])


class _Radial:
    """A judge scoring poses by the GCP's distance from the optical axis (``sign`` +1: far is better)."""

    def __init__(self, sign: float):
        self.sign = sign

    def score(self, depth, poses):
        return self.sign * np.hypot(poses[:, 0, 3], poses[:, 1, 3])


def test_source_choice_lets_the_judge_pick_between_the_ranked_choice_and_a_part_grasp():
    from shared.policies.ranking import RankedPolicy

    panda = load_hand("panda")
    depth = _vessel_from_above(0.4, 0.06, 0.006, 0.06)  # a rim grasp lies ~57 mm off the axis
    config = RankingConfig(face_below=12.0, fallbacks=("parts",), source_choice=True)

    def choose(scorer, judge, **options):
        policy = RankedPolicy(scorer, panda, CAMERA, config=replace(config, **options), judge=judge)
        return policy.choose(depth)

    rim = choose(_Constant(8.0), _Radial(+1.0))
    assert rim.seed == -2 and abs(np.hypot(*rim.T[:2, 3]) - 0.057) < 0.004
    assert choose(_Constant(8.0), _Radial(-1.0)).seed == 0  # the judge prefers the central ranked choice
    # a bias against part grasps outweighs the judge's 57 mm; above the threshold no fallback competes
    assert choose(_Constant(8.0), _Radial(+1.0), source_bias=(("parts", -1.0),)).seed == 0
    assert choose(_Constant(20.0), _Radial(+1.0)).seed == 0
    # source_parts_below: the part grasp is made only where the best so far (the ranked choice) is below it
    assert choose(_Constant(8.0), _Radial(+1.0), source_parts_below=-1.0).seed == 0
    assert choose(_Constant(8.0), _Radial(+1.0), source_parts_below=1.0).seed == -2


def test_policy_spec_records_source_choice_as_pairs_or_a_mapping():
    from training.quality.policy import PolicySpec

    for bias in ({"parts": -0.5, "faces": 1.0}, [["parts", -0.5], ["faces", 1.0]]):
        spec = PolicySpec.from_record({"policy": {"source_choice": True, "source_bias": bias,
                                                  "fallbacks": ["faces", "parts"]}})
        ranking = spec.ranking()
        assert ranking.source_choice and dict(ranking.source_bias) == {"parts": -0.5, "faces": 1.0}
    from shared.errors import InvalidInput

    with pytest.raises(InvalidInput, match="source_bias"):  # a misspelt fallback would bias nothing
        PolicySpec.from_record({"policy": {"source_bias": {"face": 3.0}}}).ranking()


@settings(max_examples=60, deadline=None)
@given(st.integers(0, 2**31 - 1), st.integers(1, 40), st.integers(1, 40), st.floats(0.05, 0.95))
def test_outline_pixels_are_what_binary_erosion_removes_in_row_major_order(seed, h, w, fill):
    """On its bounding box, the outline is the same pixels, in the same order, as on the whole image
    (masks touching the border included: scipy's zero border is the box's zero padding)."""
    mask = np.random.default_rng(seed).random((h, w)) < fill
    v, u = outline_pixels(mask)
    ev, eu = np.nonzero(mask & ~ndimage.binary_erosion(mask))
    np.testing.assert_array_equal(v, ev)
    np.testing.assert_array_equal(u, eu)


def test_clamp_index_is_np_clip_on_integer_indices():
    i = np.arange(-5, 15)
    np.testing.assert_array_equal(clamp_index(i, 10), np.clip(i, 0, 9))


@pytest.mark.parametrize("tilt_deg", [30.0, 60.0])
def test_refined_wall_grasps_close_along_the_wall_of_a_bowl_seen_from_inside(tilt_deg):
    """A generated bowl (14 cm across, 4 mm walls) open towards the camera at an angle: the wall grasps'
    first aim (the normal next to the rim) is far from the wall's normal where the jaws close; re-aimed on
    the visible surface around the GCP, most close within the friction cone (19 degrees)."""
    import trimesh

    from training.quality.primitives import _vessel

    bowl = _vessel(0.07, 0.03, 0.05, 0.004, curved=True)
    bowl.apply_translation(-bowl.bounds.mean(axis=0))
    bowl.apply_transform(trimesh.transformations.rotation_matrix(np.pi + np.deg2rad(tilt_deg), (1, 0, 0)))
    bowl.apply_translation((0.0, 0.0, 0.5))
    depth = _raycast_depth(bowl)
    levels = tuple(np.arange(0.01, 0.13, 0.01))

    def across_deg(steps: int) -> np.ndarray:
        config = SliceConfig(wall_refine_steps=steps, wall_gcp_depths_m=levels)
        poses, tilts = wall_grasps(depth, CAMERA, config)
        assert len(poses) and np.all(tilts <= SliceConfig().max_wall_tilt_deg + 1e-9)
        np.testing.assert_allclose(np.einsum("nij,nik->njk", poses[:, :3, :3], poses[:, :3, :3]),
                                   np.broadcast_to(np.eye(3), (len(poses), 3, 3)), atol=1e-9)
        _, _, faces = trimesh.proximity.closest_point(bowl, poses[:, :3, 3])
        cos = np.abs(np.einsum("ni,ni->n", bowl.face_normals[faces], poses[:, :3, 1]))
        return np.degrees(np.arccos(np.clip(cos, 0.0, 1.0)))

    raw, refined = across_deg(0), across_deg(2)
    assert np.mean(raw < 19.0) < 0.5
    assert np.mean(refined < 19.0) > 0.7
    assert np.median(refined) < 10.0
