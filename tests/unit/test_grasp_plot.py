"""`plan --png` pictures: the hand is drawn open at a few of the best grasps, approaches spread apart."""

from __future__ import annotations

import numpy as np
import pytest
import trimesh
from PIL import Image

from shared.geometry.pose import make_pose
from shared.grasping.contacts import Contacts
from shared.grasping.grasp import Grasp
from shared.grasping.plot import plot_grasps, shown_grasps
from shared.hands import load_hand
from shared.objects.model import ObjectModel, mass_properties


def _grasp(z, quality: float, at=(0.0, 0.0, 0.0)) -> Grasp:
    from shared.grasping.planners.base import frame_from_z

    return Grasp(pose=make_pose(frame_from_z(np.asarray(z, float), 0.0), at), quality=quality,
                 quality_normalized=quality, force_closure=True, contacts=Contacts.empty())


@pytest.fixture(scope="module")
def box():
    mesh = trimesh.creation.box((0.04, 0.04, 0.08))
    return ObjectModel(id="box", name="box", source="test", split="test", mesh=mesh,
                       mass=mass_properties(mesh), watertight=True)


def test_shown_grasps_are_the_best_with_spread_approaches():
    grasps = [_grasp((0, 0, -1), 0.9), _grasp((0, 0.05, -1), 0.8), _grasp((1, 0, 0), 0.5),
              _grasp((0, 1, 0), 0.3), _grasp((-1, 0, 0), 0.1)]
    assert shown_grasps(grasps, 3) == [0, 2, 3]  # 1 is 3 degrees from 0
    assert shown_grasps(grasps, 10) == [0, 2, 3, 4]
    assert shown_grasps([], 3) == []


def _ink(path) -> int:
    img = np.asarray(Image.open(path).convert("RGB")).astype(int)
    coloured = (img.max(axis=2) - img.min(axis=2)) > 60  # hand colours, not the grey object or the axes
    return int(coloured.sum())


def test_plot_draws_the_hand(box, tmp_path):
    grasps = [_grasp((0, 0, -1), 0.9, (0, 0, 0.03)), _grasp((1, 0, 0), 0.5, (-0.01, 0, 0))]
    dots = plot_grasps(box, grasps, tmp_path / "dots.png")
    hands = plot_grasps(box, grasps, tmp_path / "hands.png", hand=load_hand("panda"), hands=2)
    assert Image.open(hands).size[0] > 300
    assert _ink(hands) > 3 * max(_ink(dots), 1000)  # about 39,000 coloured pixels against 6,000
