"""``shared.typed``: the concrete classes satisfy the protocols, and importing it pulls in nothing heavy."""

from __future__ import annotations

import subprocess
import sys

import trimesh

from shared.hands import load_hand
from shared.objects.model import ObjectModel, mass_properties
from shared.typed import HandLike, ObjectLike, PredictorLike, RendererLike


def test_hand_and_object_satisfy_protocols():
    mesh = trimesh.creation.box(extents=(0.05, 0.05, 0.05))
    obj = ObjectModel(id="box", name="box", source="test", split="test", mesh=mesh,
                      mass=mass_properties(mesh), watertight=True)
    assert isinstance(obj, ObjectLike)
    assert isinstance(load_hand("panda"), HandLike)
    assert not isinstance(mesh, HandLike)


def test_renderer_and_predictor_satisfy_protocols():
    from shared.geometry.camera import CameraIntrinsics
    from shared.rendering.raycast_renderer import RaycastRenderer

    assert isinstance(RaycastRenderer(CameraIntrinsics()), RendererLike)
    assert not isinstance(object(), PredictorLike)


def test_import_is_light():
    code = ("import sys, shared.typed; "
            "print(sorted(m for m in ('shared.hands', 'shared.objects', 'trimesh') if m in sys.modules))")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=60)
    assert out.returncode == 0, out.stderr
    assert out.stdout.strip() == "[]"
