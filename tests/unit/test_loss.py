"""The paper's loss and the error measures, against hand-computed values."""

from __future__ import annotations

import math

import numpy as np
import pytest
import torch
from hypothesis import given, settings
from hypothesis import strategies as st

from training.loss import geodesic_angle, geodesic_loss, grasp_errors, loss_terms, paper_loss, wrap_angle
from training.nets import grasp_to_target, rpy_to_matrix

OMEGA = math.pi / 16


def t(rows):
    return torch.tensor(rows, dtype=torch.float64)


def test_paper_loss_hand_computed():
    # sample 1: 2 cm position error, no rotation error; sample 2: no position error, pi/16 roll error
    pred = t([[0.02, 0, 0.42, 0, 0, 0], [0.1, 0.1, 0.4, OMEGA, 0, 0]])
    target = t([[0.0, 0, 0.42, 0, 0, 0], [0.1, 0.1, 0.4, 0, 0, 0]])
    d_pos, d_rot = loss_terms(pred, target)
    assert float(d_pos) == pytest.approx(((1.0 + 0.0) / 2) ** 2)  # 0.25
    assert float(d_rot) == pytest.approx(((0.0 + 1.0) / 2) ** 2)  # 0.25
    assert float(paper_loss(pred, target)) == pytest.approx(0.5)


def test_paper_loss_uses_the_norm_not_the_squares():
    # position error (0.03, 0.04, 0) m -> norm 0.05 m -> 2.5 theta; rpy error (0.3, 0.4, 0) -> 0.5 rad
    pred = t([[0.03, 0.04, 0.0, 0.3, 0.4, 0.0]])
    target = t([[0.0, 0.0, 0.0, 0.0, 0.0, 0.0]])
    d_pos, d_rot = loss_terms(pred, target)
    assert float(d_pos) == pytest.approx(2.5**2)
    assert float(d_rot) == pytest.approx((0.5 / OMEGA) ** 2)
    # other normalisers
    assert float(paper_loss(pred, target, theta=0.05, omega=0.5)) == pytest.approx(2.0)


def test_angle_wrapping():
    pred = t([[0, 0, 0, math.pi - 0.1, 0, 0]])
    target = t([[0, 0, 0, -math.pi + 0.1, 0, 0]])
    _, unwrapped = loss_terms(pred, target)
    _, wrapped = loss_terms(pred, target, wrap_angles=True)
    assert float(unwrapped) == pytest.approx(((2 * math.pi - 0.2) / OMEGA) ** 2)
    assert float(wrapped) == pytest.approx((0.2 / OMEGA) ** 2)


@settings(max_examples=100, deadline=None)
@given(st.floats(-50, 50))
def test_wrap_angle_range_and_equivalence(a):
    w = float(wrap_angle(torch.tensor(a, dtype=torch.float64)))
    assert -math.pi <= w < math.pi
    assert math.cos(w) == pytest.approx(math.cos(a), abs=1e-9)
    assert math.sin(w) == pytest.approx(math.sin(a), abs=1e-9)


def test_geodesic_loss_hand_computed():
    # 90 degrees about z and a 4 cm offset: angle/omega = 8, pos/theta = 2 -> 64 + 4
    grasp = t([[0.0, 0.0, 0.4, 0.0, 0.0, 0.0]])
    other = t([[0.04, 0.0, 0.4, 0.0, 0.0, math.pi / 2]])
    loss = geodesic_loss(grasp_to_target(other, "6d"), grasp_to_target(grasp, "6d"))
    assert float(loss) == pytest.approx(68.0, rel=1e-6)
    # the same rotation written with wrapped yaw has no rotation error
    a = t([[0.0, 0.0, 0.4, 0.0, 0.0, math.pi - 0.01]])
    b = t([[0.0, 0.0, 0.4, 0.0, 0.0, -math.pi - 0.01]])
    assert float(geodesic_loss(grasp_to_target(a, "6d"), grasp_to_target(b, "6d"))) < 1e-4


def test_geodesic_angle_and_gradients():
    R = rpy_to_matrix(t([[0.1, 0.2, 0.3]]))
    assert float(geodesic_angle(R, R)) < 1e-2  # clamped at 1 - 1e-6: finite gradient at zero
    R.requires_grad_(True)
    geodesic_angle(R, R.detach()).sum().backward()
    assert torch.isfinite(R.grad).all()


def test_grasp_errors():
    pred = t([[0.0, 0.03, 0.4, 0.0, 0.0, 0.2], [0.0, 0.0, 0.4, 0.0, 0.0, 0.0]])
    target = t([[0.0, 0.0, 0.36, 0.0, 0.0, 0.0], [0.0, 0.0, 0.4, 0.0, 0.0, 2 * math.pi]])
    pos, rot = grasp_errors(pred, target)
    np.testing.assert_allclose(pos.numpy(), [0.05, 0.0], atol=1e-12)
    np.testing.assert_allclose(rot.numpy(), [0.2, 0.0], atol=1e-6)


def test_bad_shapes_are_rejected():
    with pytest.raises(ValueError, match=r"\(B, 6\)"):
        paper_loss(torch.zeros(4, 5), torch.zeros(4, 5))
    with pytest.raises(ValueError):
        paper_loss(torch.zeros(4, 6), torch.zeros(3, 6))
