"""End to end: depth PNGs rendered from posed objects go through ``POST /grasp`` and come back as poses
that (a) do not depend on the uploading camera's resolution or intrinsics, (b) leave the open hand free
of the object's own depth points after AVPP and, with the bundled trained model, (c) lie at the object."""

from __future__ import annotations

import numpy as np
import pytest
import trimesh
from fastapi.testclient import TestClient

from services.api import create_app
from services.api.settings import ApiSettings
from shared.avpp import depth_primitives
from shared.geometry.camera import CameraIntrinsics
from shared.geometry.pose import invert, rotation_angle_between
from shared.hands import load_hand
from shared.inference.depth_io import encode_png16
from shared.rendering.poses import PoseSamplerConfig, sample_object_pose
from shared.rendering.pybullet_renderer import PyBulletRenderer
from tests.integration.test_api_support import register_lite

TRAIN_CAM = CameraIntrinsics()
KINECT = CameraIntrinsics(640, 480, 525.0, 525.0, 319.5, 239.5)
SMALL = CameraIntrinsics(320, 240, 280.0, 275.0, 161.0, 118.0)
AT_OBJECT_M = 0.04  # the returned GCP must lie within this distance of the object's surface (or inside)


def _objects(n: int):
    from shared.objects.catalogue import Catalogue

    cat = Catalogue()
    entries = [e for e in cat.entries() if e.split not in ("train",)] or cat.entries()
    return [cat.load(e) for e in entries[:n]]


def _post(client, camera: CameraIntrinsics, depth: np.ndarray, **extra) -> dict:
    form = {"fx": camera.fx, "fy": camera.fy, "cx": camera.cx, "cy": camera.cy, **extra}
    r = client.post("/grasp", files={"depth": ("d.png", encode_png16(depth), "image/png")},
                    data={k: str(v) for k, v in form.items()})
    assert r.status_code == 200, r.text
    return r.json()


def _check_avpp_free(body: dict, camera: CameraIntrinsics, depth: np.ndarray, hand) -> None:
    """AVPP leaves the open hand free of the object's own depth points (hands module's own test).

    The points are those of the image as uploaded: the 16-bit PNG holds millimetres, so the check uses
    the depth rounded to 1 mm, exactly what the server saw (the unrounded render differs by up to 0.5 mm).
    """
    uploaded = np.round(np.asarray(depth, dtype=np.float64) * 1000.0) / 1000.0
    points, half = depth_primitives(uploaded.astype(np.float32), camera)
    T = np.array(body["pose"]["matrix"])
    assert body["avpp"]["collision_free"]
    assert not hand.collides_with_points(points, float(half.min()), T, hand.open_config())


@pytest.fixture(scope="module")
def untrained_client(tmp_path_factory):
    root = tmp_path_factory.mktemp("e2e_registry")
    # an untrained network started as training starts it, at a mean grasp 5 cm beyond the object's
    # mean visible depth (Z-compensated z = 0.47 m), approaching along the optical axis: the open hand
    # then reaches into the visible surface and AVPP has to move it back
    model_id = register_lite(root, seed=3, label_mean=(0.0, 0.0, 0.47, 0.0, 0.0, 0.0))
    with TestClient(create_app(ApiSettings(registry_root=str(root), default_model=model_id))) as c:
        yield c


@pytest.mark.slow
def test_pose_is_independent_of_the_uploading_camera(untrained_client):
    """One scene, three cameras sharing the optical centre: the network sees the same virtual view, so the
    poses mapped back to the camera frame agree (resample -> predict -> un-resample round trip)."""
    rng = np.random.default_rng(7)
    hand = load_hand("panda")
    mesh = trimesh.creation.capsule(height=0.08, radius=0.03)
    cfg = PoseSamplerConfig(lateral=0.06)
    applied = 0
    for _ in range(3):
        T_cam_obj = sample_object_pose(mesh.convex_hull.vertices, mesh.center_mass, TRAIN_CAM, cfg, rng)
        poses = []
        for camera in (TRAIN_CAM, KINECT, SMALL):
            depth = PyBulletRenderer(camera).render(mesh, T_cam_obj)
            body = _post(untrained_client, camera, depth)
            _check_avpp_free(body, camera, depth, hand)
            applied += body["avpp"]["applied"]
            poses.append(np.array(body["network_pose"]["matrix"]))
        # 640x480 and 320x240 uploads are recentred the same way: their network poses agree closely
        assert np.linalg.norm(poses[1][:3, 3] - poses[2][:3, 3]) < 0.01
        assert np.degrees(rotation_angle_between(poses[1][:3, :3], poses[2][:3, :3])) < 5.0
    assert applied >= 6, f"AVPP engaged in only {applied} of 9 requests"


def _pretrained_present() -> bool:
    from training.predictor import PRETRAINED_DIR

    return (PRETRAINED_DIR / "model.pt").is_file() and (PRETRAINED_DIR / "record.json").is_file()


def grasp_distances(client, objects, rng, hand) -> list[tuple[str, int, float, float]]:
    """For each object, a random pose, rendered by the training camera and a 640x480 one: POST /grasp,
    map the returned pose into the object frame (``T_obj_gcp = inv(T_cam_obj) @ T_cam_gcp``) and measure
    the GCP's distance to the object's surface (0 inside). Returns (name, width, distance m, shift m)."""
    results = []
    for obj in objects:
        hull = obj.mesh.convex_hull.vertices
        T_cam_obj = sample_object_pose(hull, obj.mass.center_of_mass, TRAIN_CAM, PoseSamplerConfig(), rng)
        for camera in (TRAIN_CAM, KINECT):
            depth = PyBulletRenderer(camera).render(obj, T_cam_obj)
            body = _post(client, camera, depth)
            _check_avpp_free(body, camera, depth, hand)
            T_obj_gcp = invert(T_cam_obj) @ np.array(body["pose"]["matrix"])
            p = T_obj_gcp[:3, 3]
            inside = bool(obj.mesh.contains(p[None])[0]) if obj.watertight else False
            dist = 0.0 if inside else float(trimesh.proximity.closest_point(obj.mesh, p[None])[1][0])
            results.append((obj.name, camera.width, dist, float(body["avpp"]["shift_m"])))
    return results


@pytest.mark.slow
@pytest.mark.skipif(not _pretrained_present(),
                    reason="training/pretrained/ is empty: the bundled trained model is added at integration")
def test_bundled_model_grasp_lies_at_the_object(tmp_path):
    with TestClient(create_app(ApiSettings(registry_root=str(tmp_path / "empty")))) as client:
        import json

        from training.predictor import PRETRAINED_DIR

        # the bundled policy is the default: the ranked policy when the quality network is bundled, else
        # the bundled regression network
        bundled_id = ("ranked" if (PRETRAINED_DIR / "quality.pt").is_file()
                      else json.loads((PRETRAINED_DIR / "record.json").read_text())["id"])
        assert client.get("/readyz").json()["model"] == bundled_id
        results = grasp_distances(client, _objects(4), np.random.default_rng(11), load_hand("panda"))
    at_object = [r for r in results if r[2] <= AT_OBJECT_M]
    assert len(at_object) >= 0.75 * len(results), results
