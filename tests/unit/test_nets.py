"""The networks: the paper's architecture (parameter count, TF 'SAME' pooling, TF LRN), LiteNet, rotations."""

from __future__ import annotations

import math

import numpy as np
import pytest
import torch
from hypothesis import given, settings
from hypothesis import strategies as st

from shared.errors import InvalidInput
from shared.geometry.pose import pos_rpy_to_pose
from training.nets import (
    LiteNet,
    PaperNet,
    TFSamePool,
    build_net,
    count_parameters,
    grasp_to_target,
    matrix_to_rotation_6d,
    matrix_to_rpy,
    output_to_grasp,
    rotation_6d_to_matrix,
    rpy_to_matrix,
    tf_local_response_norm,
)


def test_paper_net_has_the_papers_parameter_count():
    net = PaperNet()
    n = count_parameters(net)
    # conv1 1664 + conv2 102464 + fc1 (50*50*64)*384+384 + fc2 73920 + out 1158
    assert n == 1664 + 102464 + 50 * 50 * 64 * 384 + 384 + 384 * 192 + 192 + 192 * 6 + 6
    assert abs(n - 61.5e6) < 0.2e6  # "approximately 61.5 million trainable weights"
    assert n * 4 / 2**20 == pytest.approx(235, abs=1)  # 246 MB in the paper's decimal megabytes
    assert n * 4 / 1e6 == pytest.approx(246, abs=1)


def test_paper_net_shapes_and_layers():
    net = PaperNet().eval()
    with torch.no_grad():
        out = net(torch.full((2, 1, 200, 200), 0.42))
        assert out.shape == (2, 6)
        x = net.pool1(net.conv1(torch.zeros(1, 1, 200, 200)))
        assert x.shape == (1, 64, 100, 100)
        assert net.pool2(net.conv2(x)).shape == (1, 64, 50, 50)
    assert net.conv1.kernel_size == (5, 5) and net.conv1.stride == (1, 1) and net.conv1.out_channels == 64
    assert net.conv2.kernel_size == (5, 5) and net.conv2.out_channels == 64
    assert (net.fc1.out_features, net.fc2.out_features, net.out.out_features) == (384, 192, 6)
    assert PaperNet(rotation="6d")(torch.full((1, 200, 200), 0.42)).shape == (1, 9)


def _tf_same_maxpool(x: np.ndarray, k: int, s: int) -> np.ndarray:
    """Reference: TensorFlow 'SAME' max pooling of (H, W), written from the TF documentation."""
    h, w = x.shape
    oh, ow = -(-h // s), -(-w // s)
    ph = max((oh - 1) * s + k - h, 0)
    pw = max((ow - 1) * s + k - w, 0)
    padded = np.full((h + ph, w + pw), -np.inf)
    padded[ph // 2 : ph // 2 + h, pw // 2 : pw // 2 + w] = x
    return np.array(
        [[padded[i * s : i * s + k, j * s : j * s + k].max() for j in range(ow)] for i in range(oh)]
    )


@pytest.mark.parametrize("size", [7, 8, 200])
def test_same_pooling_matches_tensorflow_semantics(size):
    x = np.random.default_rng(size).standard_normal((size, size))
    got = TFSamePool(3, 2)(torch.from_numpy(x)[None, None])[0, 0].numpy()
    np.testing.assert_allclose(got, _tf_same_maxpool(x, 3, 2))


def test_lrn_matches_tensorflow_formula():
    rng = np.random.default_rng(1)
    x = rng.standard_normal((1, 20, 3, 3)).astype(np.float64) * 5
    got = tf_local_response_norm().double()(torch.from_numpy(x)).numpy()
    # tf.nn.lrn: sqr_sum[c] = sum_{c-4..c+4} x^2 ; out = x / (1 + 0.001/9 * sqr_sum) ** 0.75
    sq = np.pad(x**2, ((0, 0), (4, 4), (0, 0), (0, 0)))
    sqr_sum = np.stack([sq[:, c : c + 9].sum(axis=1) for c in range(20)], axis=1)
    want = x / (1.0 + (0.001 / 9.0) * sqr_sum) ** 0.75
    np.testing.assert_allclose(got, want, rtol=1e-12)


def test_lite_net_is_small_and_shapes():
    net = LiteNet().eval()
    assert count_parameters(net) < 3_000_000
    with torch.no_grad():
        depth = torch.zeros(3, 1, 200, 200)
        depth[:, :, 80:120, 90:130] = 0.42
        out = net(depth)
    assert out.shape == (3, 6) and torch.isfinite(out).all()
    assert LiteNet(rotation="6d", width=8)(depth).shape == (3, 9)


def test_lite_net_sees_where_the_object_is():
    """The output depends on where the object is in the image."""
    net = LiteNet(width=8).eval()
    a = torch.zeros(1, 1, 200, 200)
    b = torch.zeros(1, 1, 200, 200)
    a[..., 20:60, 20:60] = 0.42
    b[..., 140:180, 140:180] = 0.42
    with torch.no_grad():
        assert not torch.allclose(net(a), net(b))


def test_build_net_by_name_and_bad_input():
    assert isinstance(build_net("paper"), PaperNet)
    assert isinstance(build_net("lite", width=8), LiteNet)
    with pytest.raises(InvalidInput, match="unknown architecture"):
        build_net("vgg")
    with pytest.raises(InvalidInput, match="rotation"):
        build_net("lite", rotation="quaternion")
    with pytest.raises(InvalidInput, match="bad arguments"):
        build_net("lite", depth=3)


angles = st.tuples(
    st.floats(-math.pi + 1e-3, math.pi - 1e-3),
    st.floats(-math.pi / 2 + 1e-2, math.pi / 2 - 1e-2),
    st.floats(-math.pi + 1e-3, math.pi - 1e-3),
)


@settings(max_examples=50, deadline=None)
@given(angles)
def test_rpy_matrix_agrees_with_shared_pose_and_round_trips(rpy):
    v = np.array([0.0, 0.0, 0.0, *rpy])
    R = rpy_to_matrix(torch.tensor([rpy], dtype=torch.float64))[0].numpy()
    np.testing.assert_allclose(R, pos_rpy_to_pose(v)[:3, :3], atol=1e-12)
    back = matrix_to_rpy(torch.from_numpy(R)[None])[0].numpy()
    np.testing.assert_allclose(back, rpy, atol=1e-7)


@settings(max_examples=50, deadline=None)
@given(angles, st.floats(0.1, 10.0))
def test_6d_rotation_representation(rpy, scale):
    R = rpy_to_matrix(torch.tensor([rpy], dtype=torch.float64))
    d6 = matrix_to_rotation_6d(R) * scale  # unnormalised columns map to the same rotation
    R2 = rotation_6d_to_matrix(d6)
    np.testing.assert_allclose(R2.numpy(), R.numpy(), atol=1e-9)
    grasp = torch.tensor([[0.01, -0.02, 0.4, *rpy]], dtype=torch.float64)
    np.testing.assert_allclose(
        output_to_grasp(grasp_to_target(grasp, "6d"), "6d").numpy(), grasp.numpy(), atol=1e-7
    )
