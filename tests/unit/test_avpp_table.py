"""AVPP with a support plane: the open hand ends above the table; impossible cases are reported."""

from __future__ import annotations

import numpy as np
import pytest

from shared.avpp import AvppConfig, avpp, placed_hulls
from shared.geometry.pose import make_pose
from shared.hands import load_hand


@pytest.fixture(scope="module")
def panda():
    return load_hand("panda")


TABLE = (np.array([0.0, 0.0, -1.0]), 0.6)  # camera 0.6 m above a table seen straight down (z = 0.6)


def _lowest(hand, T, plane):
    n, off = plane
    return min(float((h.vertices @ n + off).min()) for h in placed_hulls(hand, T))


def _pose(z, tilt_deg=0.0):
    t = np.radians(tilt_deg)
    R = np.array([[1, 0, 0], [0, np.cos(t), -np.sin(t)], [0, np.sin(t), np.cos(t)]])
    return make_pose(R, [0.0, 0.0, z])


@pytest.mark.parametrize("method", ["exact", "iterative"])
@pytest.mark.parametrize("tilt", [0.0, 30.0, 60.0])
def test_hand_is_backed_off_above_the_table(panda, method, tilt):
    T = _pose(0.598, tilt)  # GCP 2 mm above the table: the open fingertips reach into it
    assert _lowest(panda, T, TABLE) < 0
    cfg = AvppConfig(method=method, step=0.002)
    res = avpp(panda, T, np.empty((0, 3)), config=cfg, plane=TABLE)
    assert res.collision_free and res.applied and res.shift_m > 0
    low = _lowest(panda, res.T_cam_gcp, TABLE)
    assert low >= cfg.table_clearance - 1e-6
    if method == "exact":  # the smallest such shift: the hand just clears the table
        assert low == pytest.approx(cfg.table_clearance, abs=1e-4)
        assert res.to_dict()["table_clearance_m"] == pytest.approx(low, abs=1e-6)
    assert res.to_dict()["limited_by"] == "support plane"
    assert "support plane" in res.to_dict()["obstacles"]


def test_points_and_table_together(panda):
    T = _pose(0.58)
    rng = np.random.default_rng(0)
    pts = np.c_[rng.uniform(-0.01, 0.01, (200, 2)), rng.uniform(0.56, 0.6, 200)]  # the object at the GCP
    res = avpp(panda, T, pts, half_sizes=0.001, plane=TABLE)
    alone = avpp(panda, T, pts, half_sizes=0.001)
    assert res.collision_free and res.shift_m >= alone.shift_m - 1e-9
    assert not panda.collides_with_points(pts, 0.001, res.T_cam_gcp, panda.open_config())
    assert _lowest(panda, res.T_cam_gcp, TABLE) >= 0


def test_approach_from_below_the_table_cannot_be_freed(panda):
    # approach axis pointing up out of the table towards the camera: backing off goes deeper
    T = make_pose(np.diag([1.0, -1.0, -1.0]), [0.0, 0.0, 0.61])
    res = avpp(panda, T, np.empty((0, 3)), plane=TABLE)
    assert not res.collision_free
    assert "below the table" in res.reason
    it = avpp(panda, T, np.empty((0, 3)), config=AvppConfig(method="iterative"), plane=TABLE)
    assert not it.collision_free


def test_no_plane_behaviour_unchanged(panda):
    T = _pose(0.58)
    pts = np.array([[0.0, 0.0, 0.59]])
    a = avpp(panda, T, pts, half_sizes=0.002)
    assert a.to_dict()["obstacles"] == ["object depth points"] and a.to_dict()["table_clearance_m"] is None


def test_grazing_approach_is_turned_towards_the_table(panda):
    """A grasp approaching nearly parallel to the table (a 60-degree camera's viewing ray) would have to back
    off far from the object; avpp_on_table turns the approach down until the table costs little shift."""
    from shared.avpp import avpp_on_table

    T = _pose(0.598, 80.0)
    rng = np.random.default_rng(1)
    pts = np.c_[rng.uniform(-0.015, 0.015, (300, 2)), rng.uniform(0.57, 0.6, 300)]
    plain = avpp(panda, T, pts, half_sizes=0.001, plane=TABLE)
    turned = avpp_on_table(panda, T, pts, 0.001, AvppConfig(), TABLE)
    assert turned.collision_free and turned.approach_tilt_deg > 0
    assert turned.shift_m <= turned.points_shift_m + 0.02 + 1e-5
    assert not plain.collision_free or plain.shift_m > turned.shift_m
    assert _lowest(panda, turned.T_cam_gcp, TABLE) >= 0
    np.testing.assert_allclose(turned.T_cam_gcp[:3, 3] + turned.shift_m * turned.T_cam_gcp[:3, 2], T[:3, 3],
                               atol=1e-9)  # the GCP stays; only the approach turned
