"""The faster default policy chooses exactly what the straightforward computation chooses.

Each shortcut of the ranked policy's hot path (issue 10 latency) is compared, bit for bit, with the
computation it replaces: the outline and the face grasp on the object's bounding box against the whole
image, the bound (per-image) scorers against scoring each set of poses from scratch, the quality network's
no-grad forward against ATen's layers, cached candidate rotations, the identity resample and the plane fit
of an object-only image. Last, whole choices of the bundled policy on rendered views of generated meshes
against a reference ``choose`` assembled from those reference computations.
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest
import torch
import torch.nn.functional as F
from scipy import ndimage

from shared.errors import InvalidInput
from shared.geometry.camera import CameraIntrinsics
from shared.policies.antipodal import SilhouetteScorer
from shared.policies.candidates import CandidateGrid, apply_params, grid_params, param_rotations
from shared.policies.faces import (
    FaceConfig,
    best_face_grasp,
    eligible_strips,
    face_grasps,
    object_face_grasp,
    pick_strip_grasp,
)
from shared.policies.labels import avpp_on_depth
from shared.policies.ranking import (
    FALLBACK_SEEDS,
    RankedPolicy,
    WeightedScorer,
    best_part_grasp,
    best_wall_grasp,
    bind_scorer,
)
from training.quality.net import CropConfig, QualityNet, _pool2, grasp_crops

CAMERA = CameraIntrinsics()
INTRINSICS = (CAMERA.fx, CAMERA.fy, CAMERA.cx, CAMERA.cy)


def _whole_image_outline(depth: np.ndarray, sigma: float) -> tuple[np.ndarray, np.ndarray]:
    """The outline as computed before the bounding-box crop: Gaussian and gradient over the whole image."""
    mask = depth > 0
    gv, gu = np.gradient(ndimage.gaussian_filter(mask.astype(float), sigma))
    g = -np.stack([gu, gv], axis=-1)
    norm = np.linalg.norm(g, axis=-1, keepdims=True)
    return mask, np.where(norm > 1e-6, g / np.maximum(norm, 1e-12), 0.0)


def _blob(shape=(200, 200), box=(60, 140, 70, 130), seed=0) -> np.ndarray:
    """A depth image (m) with a ragged object inside ``box`` (v0, v1, u0, u1), 0 elsewhere."""
    rng = np.random.default_rng(seed)
    depth = np.zeros(shape, np.float32)
    v0, v1, u0, u1 = box
    patch = rng.uniform(0.38, 0.45, (v1 - v0, u1 - u0)).astype(np.float32)
    patch[rng.random(patch.shape) < 0.15] = 0.0
    depth[v0:v1, u0:u1] = ndimage.uniform_filter(patch, 3)
    return depth


BOXES = [(60, 140, 70, 130), (0, 50, 0, 40), (150, 200, 170, 200), (0, 200, 0, 200), (99, 100, 99, 100),
         (3, 20, 90, 120)]


@pytest.mark.parametrize("box", BOXES)
def test_outline_on_the_object_box_equals_the_whole_image(box):
    depth = _blob(box=box)
    scorer = SilhouetteScorer(CAMERA)
    mask, normals = scorer._outline(depth)
    ref_mask, ref_normals = _whole_image_outline(depth, scorer.config.mask_sigma_px)
    assert np.array_equal(mask, ref_mask) and np.array_equal(normals, ref_normals)


def test_outline_of_an_empty_image_has_no_normals():
    mask, normals = SilhouetteScorer(CAMERA)._outline(np.zeros((50, 60), np.float32))
    assert not mask.any() and normals.shape == (50, 60, 2) and not normals.any()


def _tilted_box_depth(u0: int, v0: int, size: int = 60, slope: float = 0.3) -> np.ndarray:
    """A flat face tilted about the image's vertical axis, ``size`` pixels square at ``(u0, v0)``."""
    depth = np.zeros((200, 200), np.float32)
    uu = np.arange(size, dtype=np.float32)
    face = 0.42 + slope * uu * 0.42 / CAMERA.fx
    u1, v1 = min(200, u0 + size), min(200, v0 + size)
    depth[v0:v1, u0:u1] = face[None, : u1 - u0]
    return depth


@pytest.mark.parametrize("u0, v0", [(70, 70), (0, 0), (150, 20), (10, 150)])
def test_face_grasp_on_the_object_box_equals_the_whole_image(u0, v0):
    depth = _tilted_box_depth(u0, v0)
    whole = best_face_grasp(depth, CAMERA, FaceConfig())
    boxed = object_face_grasp(depth, CAMERA, FaceConfig())
    assert whole is not None  # a flat face: the face grasp exists
    assert np.array_equal(whole, boxed)


def test_face_grasp_of_a_ragged_object_equals_the_whole_image():
    for seed, box in enumerate(BOXES[:3]):
        depth = _blob(box=box, seed=seed)
        whole, boxed = best_face_grasp(depth, CAMERA), object_face_grasp(depth, CAMERA)
        assert (whole is None) == (boxed is None)
        assert whole is None or np.array_equal(whole, boxed)


class _Sum:
    """A scorer without ``bind``: the sum of the pose's translation; counts its calls."""

    calls = 0

    def score(self, depth, poses):
        _Sum.calls += 1
        return np.asarray(poses)[:, :3, 3].sum(axis=1) + float(np.asarray(depth).sum())


def test_bound_scorers_equal_scoring_from_scratch():
    depth = _blob()
    rng = np.random.default_rng(1)
    seed = np.eye(4)
    seed[:3, 3] = [0.0, 0.0, 0.42]
    poses = apply_params(seed, np.column_stack([rng.uniform(0, np.pi, 50), rng.uniform(0, 0.4, 50),
                                                rng.uniform(0, 6, 50), rng.uniform(-0.01, 0.02, 50),
                                                rng.normal(0, 0.003, (50, 2))]))
    sil = SilhouetteScorer(CAMERA)
    weighted = WeightedScorer((sil, _Sum()), (1.0, 3.0))
    for scorer in (sil, weighted, _Sum()):
        bound = bind_scorer(scorer, depth)
        for subset in (poses, poses[:7], poses[::3], poses[:0]):
            assert np.array_equal(bound(subset), scorer.score(depth, subset))


def test_quality_net_no_grad_forward_is_bit_identical_to_atens_layers():
    torch.manual_seed(0)
    net = QualityNet(width=24).eval()
    g = torch.Generator().manual_seed(0)
    for n in (1, 2, 3, 6, 17, 181):
        crops, feats = torch.randn(n, 4, 24, 24, generator=g), torch.randn(n, 7, generator=g)
        with torch.enable_grad():
            ref = net(crops, feats).detach()  # nn.Sequential: ATen's convolutions, max-pools and ReLUs
        with torch.inference_mode():
            fast = net(crops, feats)
        with torch.no_grad():
            fast2 = net(crops, feats)
        assert torch.equal(fast, ref) and torch.equal(fast2, ref), n
    with torch.no_grad():  # the oneDNN copy follows weights changed in place
        net.conv[2].weight.mul_(1.5)
        fast = net(crops, feats)
    with torch.enable_grad():
        assert torch.equal(fast, net(crops, feats).detach())
    assert "_onednn" not in "".join(net.state_dict())  # the state dict is unchanged


def _reference_outermost(inside: np.ndarray, s: np.ndarray):
    """The outermost samples as found before the latency work: masked argmax / argmin over all samples."""
    n = inside.shape[0]
    rows = np.arange(n)
    flat = inside.reshape(n, -1)
    s_all = np.broadcast_to(s[:, None, :], inside.shape).reshape(n, -1)
    masked = np.where(flat, s_all, -np.inf)
    k_plus = np.argmax(masked, axis=1)
    s_plus = masked[rows, k_plus]
    masked = np.where(flat, s_all, np.inf)
    k_minus = np.argmin(masked, axis=1)
    return inside.any(axis=(1, 2)), k_plus, s_plus, k_minus, masked[rows, k_minus]


def test_outermost_samples_equal_the_masked_argmax():
    from shared.policies.antipodal import _outermost

    rng = np.random.default_rng(4)
    for trial in range(200):
        n, lines, steps = int(rng.integers(1, 60)), int(rng.integers(1, 5)), int(rng.integers(1, 60))
        density = rng.uniform(0.0, 1.0) * rng.random((n, 1, 1))
        inside = rng.random((n, lines, steps)) < density
        inside[rng.random(n) < 0.2] = False  # lines that miss the object
        s = rng.uniform(1.0, 30.0, n)[:, None] * np.linspace(-1.0, 1.0, steps)[None]
        if trial % 10 == 0:  # not increasing (a NaN pose): the masked argmax itself
            s[0, 0] = np.nan
        for got, want in zip(_outermost(inside, s), _reference_outermost(inside, s), strict=True):
            assert np.array_equal(got, want, equal_nan=True), trial


def test_silhouette_scores_equal_the_reference_computation(monkeypatch):
    import shared.policies.antipodal as antipodal

    depth = _blob()
    poses = _poses(depth, 400, seed=8)
    scorer = SilhouetteScorer(CAMERA)
    fast = scorer.score(depth, poses)
    monkeypatch.setattr(antipodal, "_outermost", _reference_outermost)
    assert np.array_equal(fast, scorer.score(depth, poses))
    assert np.isfinite(fast).sum() > 5  # some poses score (not only -inf against -inf)


def test_bound_torch_scorer_equals_the_network_on_each_batch(monkeypatch):
    """The bound quality scorer (features kept per pose, a large batch convolved on two threads) gives
    the logits of ``QualityNet.score`` on the same batch, bit for bit: conv features are row-independent
    on the oneDNN path, and the head runs on the whole batch."""
    from training.quality import policy as quality_policy
    from training.quality.net import flip_jaws
    from training.quality.policy import TorchScorer

    monkeypatch.setattr(quality_policy, "idle_cores", lambda: 8)  # split even on a busy test machine
    torch.manual_seed(0)
    net = QualityNet(width=24).eval()
    depth = _blob()
    poses = _poses(depth, 300, seed=3)
    d, P = torch.from_numpy(depth), torch.from_numpy(poses.astype(np.float32))
    rng = np.random.default_rng(0)
    for threads in (1, 2, 3):
        for symmetric in (False, True):
            scorer = TorchScorer(net, CAMERA, symmetric=symmetric, threads=threads)
            bound = scorer.bind(depth)
            # one pose (no batch), one new pose beside a kept one (convolved as a batch of two), a few
            # new ones, random batches (some split over the threads), all; then again with all kept
            batches = [np.arange(1), np.arange(5, 6), np.arange(4), np.array([2, 3, 9]), np.arange(3, 40, 7)]
            batches += [np.sort(rng.choice(300, n, replace=False)) for n in (2, 33, 64, 180)]
            batches += [np.arange(300)]
            for idx in batches + batches[::-1]:
                with torch.inference_mode():
                    both = P[idx] if not symmetric else torch.cat([P[idx], flip_jaws(P[idx])])
                    ref = net.score(d, both, INTRINSICS)
                    if symmetric:
                        ref = 0.5 * (ref[: len(idx)] + ref[len(idx):])
                assert np.array_equal(bound(poses[idx]), ref.numpy()), (threads, symmetric, len(idx))
    assert TorchScorer(net, CAMERA).bind(depth)(poses[:0]).shape == (0,)


def test_quality_threads_from_the_environment(monkeypatch):
    from training.quality.policy import THREADS_ENV, default_conv_threads

    monkeypatch.setenv(THREADS_ENV, "3")
    assert default_conv_threads() == 3
    monkeypatch.setenv(THREADS_ENV, "0")
    with pytest.raises(InvalidInput):
        default_conv_threads()
    monkeypatch.delenv(THREADS_ENV)
    assert default_conv_threads() in (1, 2)


def test_idle_cores_reads_the_runnable_tasks():
    from training.quality.policy import idle_cores

    assert 0 <= idle_cores()


def _poses(depth: np.ndarray, n: int, seed: int) -> np.ndarray:
    """``n`` GCP poses (n, 4, 4) over the object of ``depth``: random psi, small tilts, depth 0.38-0.47 m."""
    from scipy.spatial.transform import Rotation

    rng = np.random.default_rng(seed)
    v, u = np.nonzero(depth > 0)
    pick = rng.integers(0, len(u), n)
    z = rng.uniform(0.38, 0.47, n)
    out = np.tile(np.eye(4), (n, 1, 1))
    out[:, :3, :3] = Rotation.from_euler("zx", np.column_stack([rng.uniform(0, np.pi, n),
                                                                 rng.normal(0, 0.2, n)])).as_matrix()
    out[:, 0, 3] = (u[pick] - CAMERA.cx) * z / CAMERA.fx
    out[:, 1, 3] = (v[pick] - CAMERA.cy) * z / CAMERA.fy
    out[:, 2, 3] = z
    return out


def _reference_crops(image: torch.Tensor, poses: torch.Tensor, fx, fy, cx, cy, crop=CropConfig()):
    """Crops and features of one image as ``grasp_crops`` computed them before the latency work."""
    from training.quality.net import Z_TARGET, crop_frames

    h, w = image.shape
    p = poses[:, :3, 3]
    z = p[:, 2].clamp(min=1e-3)
    u, v = fx * p[:, 0] / z + cx, fy * p[:, 1] / z + cy
    psi, R_crop = crop_frames(poses)
    r_u, r_v = crop.half_width_m * fx / z, crop.half_width_m * fy / z
    c, s = torch.cos(psi), torch.sin(psi)
    theta = torch.zeros(len(poses), 2, 3)
    theta[:, 0, 0], theta[:, 0, 1] = r_u * c * 2 / w, -r_u * s * 2 / w
    theta[:, 1, 0], theta[:, 1, 1] = r_v * s * 2 / h, r_v * c * 2 / h
    theta[:, 0, 2], theta[:, 1, 2] = (u + 0.5) * 2 / w - 1, (v + 0.5) * 2 / h - 1
    grid = F.affine_grid(theta, [len(poses), 1, crop.size, crop.size], align_corners=False)
    valid_px = (image > 0).float()
    src = torch.stack([image * valid_px, valid_px])[None]
    sampled = F.grid_sample(src, grid.clone().reshape(1, -1, crop.size, 2), mode="bilinear",
                            padding_mode="zeros", align_corners=False)
    both = sampled[0].reshape(2, len(poses), crop.size, crop.size).transpose(0, 1).contiguous()
    weight = both[:, 1:2]
    valid = (weight > 0.5).float()
    d = both[:, 0:1] / weight.clamp(min=1e-6)
    rel = ((d - z[:, None, None, None]) / crop.depth_scale_m).clamp(-2.0, 2.0)
    rel = torch.where(valid > 0, rel, torch.full_like(rel, 2.0))
    cell = 2 * crop.half_width_m / crop.size
    pd, pv = F.pad(d, (1, 1, 1, 1), mode="replicate"), F.pad(valid, (1, 1, 1, 1))
    gx = (pd[:, :, 1:-1, 2:] - pd[:, :, 1:-1, :-2]) / (2 * cell)
    gy = (pd[:, :, 2:, 1:-1] - pd[:, :, :-2, 1:-1]) / (2 * cell)
    ok_x = pv[:, :, 1:-1, 2:] * pv[:, :, 1:-1, :-2] * valid
    ok_y = pv[:, :, 2:, 1:-1] * pv[:, :, :-2, 1:-1] * valid
    slopes = torch.cat([(gx * ok_x).clamp(-3.0, 3.0), (gy * ok_y).clamp(-3.0, 3.0)], dim=1)
    feats = torch.cat([R_crop[:, :, 1], R_crop[:, :, 2], ((z - Z_TARGET) / crop.depth_scale_m)[:, None]], 1)
    return torch.cat([rel, valid, slopes], dim=1), feats


def test_crops_equal_the_reference_computation():
    from scipy.spatial.transform import Rotation

    g = torch.Generator().manual_seed(6)
    images = torch.from_numpy(np.stack([_blob(seed=1), _blob(box=(0, 60, 100, 200), seed=2)]))
    poses = torch.eye(4).repeat(40, 1, 1)
    poses[:, :3, :3] = torch.from_numpy(Rotation.random(40, random_state=7).as_matrix().astype(np.float32))
    poses[:, :3, 3] = torch.tensor([0.0, 0.0, 0.41]) + 0.03 * torch.randn(40, 3, generator=g)
    index = torch.randint(0, 2, (40,), generator=g)
    for i in (0, 1):
        crops, feats = grasp_crops(images[i], poses, *INTRINSICS)
        ref_crops, ref_feats = _reference_crops(images[i], poses, *INTRINSICS)
        assert torch.equal(crops, ref_crops) and torch.equal(feats, ref_feats)
    crops, _ = grasp_crops(images, poses, *INTRINSICS, image_index=index)
    for i in (0, 1):
        sel = index == i
        assert torch.equal(crops[sel], _reference_crops(images[i], poses[sel], *INTRINSICS)[0])


@pytest.mark.parametrize("shape", [(5, 3, 12, 12), (2, 8, 7, 9), (1, 1, 2, 2)])
def test_pool2_equals_max_pool2d(shape):
    x = torch.randn(*shape, generator=torch.Generator().manual_seed(2))
    assert torch.equal(_pool2(x), torch.nn.functional.max_pool2d(x, 2))


def test_candidates_with_cached_rotations_are_identical():
    params = grid_params(CandidateGrid(depths_m=(-0.005, 0.005, 0.015, 0.025)))
    rotations = param_rotations(params)
    rng = np.random.default_rng(3)
    from scipy.spatial.transform import Rotation

    for R in Rotation.random(4, random_state=4).as_matrix():
        T = np.eye(4)
        T[:3, :3], T[:3, 3] = R, rng.normal(0, 0.05, 3) + [0, 0, 0.42]
        assert np.array_equal(apply_params(T, params, rotations), apply_params(T, params))
    with pytest.raises(InvalidInput, match="rotations"):
        apply_params(np.eye(4), params, (rotations[0][:3], rotations[1][:3]))


def test_identity_resample_passes_the_image_and_equals_the_warp():
    from shared.inference.resample import resample_to_network, warp_depth

    depth = _blob()
    depth[5, 5], depth[6, 6], depth[7, 7] = np.inf, np.nan, -1.0
    with np.errstate(invalid="ignore"):
        ref = warp_depth(depth, CAMERA, CAMERA, np.eye(3))
    res = resample_to_network(depth, CAMERA, CAMERA, mode="soft")
    assert np.array_equal(res.R_cam_V, np.eye(3)) and np.array_equal(res.depth, ref)
    assert res.depth.dtype == np.float32 and not res.identity


def test_object_only_image_fits_no_plane_and_draws_nothing():
    from shared.inference.plane import find_support_plane

    depth = _blob()  # no valid border pixel
    rng = np.random.default_rng(5)
    state = rng.bit_generator.state
    assert find_support_plane(depth, CAMERA, rng=rng) is None
    assert rng.bit_generator.state == state


# --- whole choices: the bundled policy against a reference choose ------------------------------------


class _ReferenceSilhouette(SilhouetteScorer):
    """The silhouette score with its outline computed over the whole image at every call."""

    def score(self, depth, poses):
        mask, normals = _whole_image_outline(np.asarray(depth), self.config.mask_sigma_px)
        return self._score(np.asarray(depth), mask, normals, poses)


class _ReferenceNet:
    """Quality-network logits through ATen's layers (autograd on), crops sampled per image index."""

    def __init__(self, net: QualityNet, camera):
        self.net, self.intrinsics = net, (camera.fx, camera.fy, camera.cx, camera.cy)

    def score(self, depth, poses):
        d = torch.from_numpy(np.ascontiguousarray(depth, dtype=np.float32))
        P = torch.from_numpy(np.asarray(poses, dtype=np.float32))
        with torch.enable_grad():
            crops, feats = grasp_crops(d, P, *self.intrinsics, crop=self.net.crop,
                                       image_index=torch.zeros(len(P), dtype=torch.long))
            x = self.net.conv(crops).flatten(1)
            return self.net.head(torch.cat([x, feats], dim=1))[:, 0].detach().numpy()


def _reference_choose(policy: RankedPolicy, scorers, weights, depth: np.ndarray):
    """``RankedPolicy.choose`` as it was written before the latency work: every score from scratch."""
    def total(poses):
        out, live = np.zeros(len(poses)), np.arange(len(poses))
        for scorer, weight in zip(scorers, weights, strict=True):
            if not live.size:
                break
            out[live] = out[live] + weight * np.asarray(scorer.score(depth, poses[live]), dtype=float)
            live = live[np.isfinite(out[live])]
        return out

    cands = np.concatenate([apply_params(T, policy._params) for T in policy.seeds(depth)])
    scores = total(cands)
    top = np.argsort(-scores)[: policy.config.top_k]
    shifted, _, free = avpp_on_depth(policy.hand, cands[top], depth, policy.camera)
    after = np.where(free, total(shifted), -np.inf)
    best = int(top[int(np.argmax(after))]) if np.isfinite(after).any() else int(top[0])
    score = float(np.max(after))
    config = policy.config
    ranked = (cands[best], best // len(policy._params))
    tried = [n for n in config.fallbacks if config.below(n) is not None and score < config.below(n)]
    if config.source_choice:
        T, seed = _reference_sources(policy, scorers[-1], depth, tried, ranked,
                                     shifted[int(np.argmax(after))] if np.isfinite(after).any() else None)
        return T, score, seed
    for name in tried:  # the part grasp is not part of the latency work: taken as it is
        T = _reference_fallback(policy, name, depth)
        if T is not None:
            return T, score, FALLBACK_SEEDS[name]
    return ranked[0], score, ranked[1]


def _reference_fallback(policy: RankedPolicy, name: str, depth: np.ndarray):
    config = policy.config
    flat = replace(config.faces, max_spread_deg=config.flat_face_spread_deg)
    return (best_face_grasp(depth, policy.camera, config.faces) if name == "faces" else
            best_face_grasp(depth, policy.camera, flat) if name == "flat_faces" else
            pick_strip_grasp(face_grasps(depth, policy.camera, config.faces), config.faces)
            if name == "strips" else
            best_wall_grasp(depth, policy.hand, policy.camera, config.parts, config.part_top_k)
            if name == "walls" else
            best_part_grasp(depth, policy.hand, policy.camera, config.parts, config.part_top_k,
                            config.part_min_score, policy._part_copies))


def _reference_sources(policy: RankedPolicy, judge, depth, tried, ranked, ranked_free):
    """``source_choice`` written out: every option after AVPP, judged one by one (pose, seed)."""
    config, bias = policy.config, dict(policy.config.source_bias)

    def judged(pose_after, offset):
        return -np.inf if pose_after is None else float(judge.score(depth, pose_after[None])[0]) + offset

    options = [(ranked[0], ranked[1], judged(ranked_free, 0.0))]
    walls_last = config.source_walls_below is not None
    for name in tried:
        lazy = name == "parts" or (name == "walls" and not walls_last)
        if lazy and config.source_parts_below is not None and \
                max(o[2] for o in options if o[1] not in (-2, -3)) >= config.source_parts_below:
            continue
        if name == "walls" and walls_last and max(o[2] for o in options) >= config.source_walls_below:
            continue
        if name == "strips":  # the strip grasps of the strip_options most visible narrow faces
            found = list(eligible_strips(face_grasps(depth, policy.camera, config.faces),
                                         config.faces)[: max(1, config.strip_options)])
        else:
            found = [T] if (T := _reference_fallback(policy, name, depth)) is not None else []
        for T in found:
            shifted, _, free = avpp_on_depth(policy.hand, T[None], depth, policy.camera)
            options.append((T, FALLBACK_SEEDS[name], judged(shifted[0] if free[0] else None,
                                                            bias.get(name, 0.0))))
    if not np.isfinite([o[2] for o in options]).any():
        return options[min(1, len(options) - 1)][:2]
    return max(options, key=lambda o: o[2])[:2]


@pytest.fixture(scope="module")
def bundled_policy():
    from training.predictor import PRETRAINED_DIR
    from training.quality.policy import load_ranked_predictor

    policy = load_ranked_predictor(PRETRAINED_DIR, None)
    if policy is None:
        pytest.skip("no bundled quality network in training/pretrained/")
    return policy


def _views(tmp_path, count: int, kinds: tuple[str, ...] = ()):
    """Network inputs of rendered views of generated meshes (``kinds``, default boxes, cylinders, capsules,
    ellipsoids), and a flat plate face-on."""
    from shared.inference.pipeline import prepare_network_input
    from shared.objects.mesh_import import import_mesh
    from shared.rendering import get_renderer
    from shared.rendering.poses import PoseSamplerConfig
    from shared.rendering.views import render_view
    from training.quality.primitives import KINDS, primitive_mesh

    kinds = kinds or KINDS
    renderer = get_renderer("pybullet", CAMERA)
    rng = np.random.default_rng(11)
    out = []
    for i in range(count):
        path = tmp_path / f"prim-{i}.stl"
        primitive_mesh(kinds[i % len(kinds)], rng).export(path)
        obj = import_mesh(path, name=f"prim-{i}")
        depth, _ = render_view(obj, np.asarray(obj.mesh.convex_hull.vertices), renderer, PoseSamplerConfig(),
                               np.random.default_rng([i, 5]))
        out.append(prepare_network_input(depth, CAMERA, None, True, 200).network_input)
    plate = np.zeros((200, 200), np.float32)
    plate[40:160, 30:170] = 0.42  # a 20 x 17 cm plate face-on: no candidate fits, the face grasp answers
    out.append(plate)
    return out


def _choices_equal_the_reference(policy, views) -> list[int]:
    scorer = policy.scorer
    assert isinstance(scorer, WeightedScorer) and isinstance(scorer.scorers[0], SilhouetteScorer)
    refs = (_ReferenceSilhouette(policy.camera, scorer.scorers[0].config),
            _ReferenceNet(scorer.scorers[1].net, policy.camera))
    seeds = []
    for depth in views:
        T_ref, score_ref, seed_ref = _reference_choose(policy, refs, scorer.weights, depth)
        choice = policy.choose(depth)
        assert np.array_equal(choice.T, T_ref)
        assert choice.score == score_ref and choice.seed == seed_ref
        assert set(choice.timings_ms) >= {"seeds", "score", "avpp", "rescore"}
        seeds.append(choice.seed)
    return seeds


def test_bundled_policy_choices_equal_the_reference(bundled_policy, tmp_path):
    seeds = _choices_equal_the_reference(bundled_policy, _views(tmp_path, 10))
    assert -1 in seeds and 0 in seeds  # both the ranked choice and the face grasp were compared


def test_wall_grasp_as_last_source_chooses_what_the_reference_chooses(bundled_policy, tmp_path):
    """Cups, bowls and mugs with the bundled network and the wall grasp as the last source (the option the
    eighth session measured and did not bundle): the part and wall grasps share the image's slices, and
    each choice equals the reference's, which makes every source on its own."""
    from training.predictor import PRETRAINED_DIR
    from training.quality.policy import PolicySpec, load_ranked_predictor
    from training.quality.train import load_quality_record

    spec = PolicySpec.from_record(load_quality_record(PRETRAINED_DIR))
    walls = replace(spec, fallbacks=(*spec.fallbacks, "walls"),
                    source_bias=(*spec.source_bias, ("walls", 4.0)), source_walls_below=-2.0,
                    wall_depths_m=(0.012, 0.022, 0.035, 0.05, 0.07, 0.09, 0.11))
    policy = load_ranked_predictor(PRETRAINED_DIR, None, spec=walls)
    seeds = _choices_equal_the_reference(policy, _views(tmp_path, 12, ("cup", "bowl", "mug")))
    assert -3 in seeds and -2 in seeds


def test_bundled_policy_strip_grasps_choose_what_the_reference_chooses(bundled_policy, tmp_path):
    """Slabs (packaging-sized boxes) with the bundled policy: the strip grasp competes with the others,
    made from the face grasps of the object's box as the reference makes it on the whole image, and wins
    somewhere."""
    assert "strips" in bundled_policy.config.fallbacks
    seeds = _choices_equal_the_reference(bundled_policy, _views(tmp_path, 10, ("slab",)))
    assert FALLBACK_SEEDS["strips"] in seeds
