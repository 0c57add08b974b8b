"""End to end on rendered tabletop scenes (built-in objects on a table, tilted 640x480 and 1280x720 cameras,
only the intrinsics in the request): the grasp lies at the object, above the table, and the open hand is
free of the table mesh and of the object's depth points. Also: a camera file as the ``camera`` part, and a
hand the model was not trained for is a 422."""

from __future__ import annotations

import json

import numpy as np
import pytest
from fastapi.testclient import TestClient

from services.api import create_app
from services.api.settings import ApiSettings
from shared.hands import load_hand
from shared.inference.depth_io import encode_png16
from shared.rendering.pybullet_renderer import PyBulletRenderer
from shared.rendering.tabletop import HD, VGA, render_tabletop
from tests.e2e.test_grasp_roundtrip import AT_OBJECT_M, _pretrained_present

pytestmark = pytest.mark.skipif(not _pretrained_present(), reason="no bundled model in training/pretrained/")


@pytest.fixture(scope="module")
def client(tmp_path_factory):
    with TestClient(create_app(ApiSettings(registry_root=str(tmp_path_factory.mktemp("empty"))))) as c:
        yield c


def _form(cam):
    return {"fx": str(cam.fx), "fy": str(cam.fy), "cx": str(cam.cx), "cy": str(cam.cy)}


@pytest.mark.slow
@pytest.mark.parametrize("object_id, camera, tilt", [("rnd-093", VGA, 45.0), ("rnd-090", HD, 60.0),
                                                    ("rnd-085", VGA, 30.0)])
def test_tabletop_grasp_at_the_object_above_the_table(client, object_id, camera, tilt):
    import trimesh

    from shared.avpp import depth_primitives, placed_hulls
    from shared.geometry.pose import invert, transform_points
    from shared.objects.catalogue import Catalogue

    cat = Catalogue()
    obj = cat.load(cat.get(object_id))
    scene = render_tabletop(obj, PyBulletRenderer(camera), tilt, np.random.default_rng(3))
    r = client.post("/grasp", files={"depth": ("d.png", encode_png16(scene.depth), "image/png")},
                    data=_form(camera))
    assert r.status_code == 200, r.text
    body = r.json()
    assert body["segmentation"]["plane"]["source"] == "fitted"
    assert body["segmentation"]["plane"]["tilt_deg"] == pytest.approx(tilt, abs=1.5)
    assert "support plane" in body["avpp"]["obstacles"] and body["avpp"]["collision_free"]
    T = np.array(body["pose"]["matrix"])
    p_obj = (invert(scene.T_cam_obj) @ T)[:3, 3]
    dist = float(trimesh.proximity.closest_point(obj.mesh, p_obj[None])[1][0])
    assert dist <= AT_OBJECT_M or bool(obj.mesh.contains(p_obj[None])[0])
    assert scene.height_above_table(T[None, :3, 3])[0] > 0
    hand = load_hand("panda")
    for hull in placed_hulls(hand, T):  # each convex hull contains its link's collision mesh
        assert transform_points(scene.T_table_cam, hull.vertices)[:, 2].min() >= 0
    pts, half = depth_primitives(np.round(scene.object_depth * 1000) / 1000, camera)
    assert not hand.collides_with_points(pts, float(half.min()), T, hand.open_config())


def test_camera_file_part_and_foreign_hand(client):
    from shared.objects.catalogue import Catalogue

    cat = Catalogue()
    obj = cat.load(cat.get("rnd-093"))
    scene = render_tabletop(obj, PyBulletRenderer(VGA), 45.0, np.random.default_rng(3))
    png = encode_png16(scene.depth)
    realsense = json.dumps({"width": 640, "height": 480, "fx": VGA.fx, "fy": VGA.fy, "ppx": VGA.cx,
                            "ppy": VGA.cy, "model": "Brown Conrady", "coeffs": [0, 0, 0, 0, 0]})
    r = client.post("/grasp", files={"depth": ("d.png", png, "image/png"),
                                     "camera": ("cam.json", realsense.encode(), "application/json")})
    assert r.status_code == 200, r.text
    assert r.json()["camera"]["fx"] == VGA.fx
    r = client.post("/grasp", files={"depth": ("d.png", png, "image/png")}, data={**_form(VGA),
                                                                                  "hand": "three_finger"})
    assert r.status_code == 422 and "panda" in r.json()["error"]["message"]
    r = client.post("/grasp", files={"depth": ("d.png", png, "image/png")}, data={**_form(VGA),
                                                                                  "hand": "three_finger",
                                                                                  "model": "pretrained"})
    assert r.status_code == 422 and "panda" in r.json()["error"]["message"]  # the regression network too
    small = b"width: 320\nheight: 240\nK: [1,0,1,0,1,1,0,0,1]\n"
    r = client.post("/grasp", files={"depth": ("d.png", png, "image/png"), "camera": ("c.yaml", small)})
    assert r.status_code == 422 and "320 x 240" in r.json()["error"]["message"]
