"""Position targets relative to the object points (shared/inference/anchor.py) and the jaw-symmetric
rotation error (training/loss.py)."""

from __future__ import annotations

import math

import numpy as np
import pytest
import torch
from hypothesis import given, settings
from hypothesis import strategies as st

from shared.errors import InvalidInput
from shared.geometry.camera import CameraIntrinsics
from shared.inference.anchor import depth_centroid, position_offset
from training.loss import geodesic_loss, jaw_flip, rotation_error
from training.nets import matrix_to_rotation_6d

CAM = CameraIntrinsics(width=40, height=30, fx=50.0, fy=50.0, cx=19.5, cy=14.5)


def test_centroid_of_a_fronto_parallel_patch_is_its_centre():
    depth = np.zeros((30, 40), np.float32)
    depth[5:15, 20:30] = 0.5  # pixels u 20..29, v 5..14 at 0.5 m
    c = depth_centroid(depth, CAM)
    assert c == pytest.approx([(24.5 - 19.5) / 50 * 0.5, (9.5 - 14.5) / 50 * 0.5, 0.5])
    off = position_offset(depth, CAM, "centroid")
    assert off == pytest.approx([c[0], c[1], 0.0])
    assert (position_offset(depth, CAM, "camera") == 0).all()


def test_bad_inputs_are_clear_errors():
    with pytest.raises(InvalidInput, match="no valid"):
        depth_centroid(np.zeros((30, 40)), CAM)
    with pytest.raises(InvalidInput, match="unknown position target"):
        position_offset(np.ones((30, 40)), CAM, "table")


def _rotation(rng: np.random.Generator) -> torch.Tensor:
    q, r = np.linalg.qr(rng.normal(size=(3, 3)))
    q = q * np.sign(np.diag(r))
    if np.linalg.det(q) < 0:
        q[:, 0] = -q[:, 0]
    return torch.tensor(q[None], dtype=torch.float64)


@settings(max_examples=40, deadline=None)
@given(st.integers(0, 2**31 - 1))
def test_symmetric_error_is_the_nearer_jaw_flip(seed):
    rng = np.random.default_rng(seed)
    R_pred, R_label = _rotation(rng), _rotation(rng)
    plain = rotation_error(R_pred, R_label)
    flipped = rotation_error(R_pred, jaw_flip(R_label))
    sym = rotation_error(R_pred, R_label, symmetric=True)
    assert float(sym) == pytest.approx(min(float(plain), float(flipped)), abs=1e-9)
    # the flip is a half turn about the approach (z) axis: same z column, 180 degrees away
    assert torch.allclose(jaw_flip(R_label)[0, :, 2], R_label[0, :, 2])
    assert float(rotation_error(R_label, jaw_flip(R_label), eps=0.0)) == pytest.approx(math.pi, abs=1e-6)
    # a prediction equal to either jaw order has no symmetric error
    assert float(rotation_error(jaw_flip(R_label), R_label, symmetric=True, eps=0.0)) < 1e-6


def test_symmetric_loss_does_not_penalise_the_flipped_label():
    rng = np.random.default_rng(3)
    R = _rotation(rng).float()
    pos = torch.tensor([[0.01, -0.02, 0.4]])
    label = torch.cat([pos, matrix_to_rotation_6d(R)], 1)
    pred = torch.cat([pos, matrix_to_rotation_6d(jaw_flip(R))], 1)
    assert float(geodesic_loss(pred, label, symmetric=True)) < 1e-3
    assert float(geodesic_loss(pred, label)) > 100.0  # (pi / (pi / 16)) ** 2 = 256
