"""Grasp regression networks (paper section III-D) and a CPU-fast variant.

Every network maps a batch of Z-compensated depth images ``(B, 1, 200, 200)``
float32 metres (0 = invalid pixel, valid pixels have mean 0.42 m) to a grasp in
the camera's optical frame:

* ``rotation="rpy"`` (paper setting, default): ``(B, 6)`` = position (x, y, z)
  metres + roll-pitch-yaw radians (extrinsic X-Y-Z, ``shared.geometry.pose``).
* ``rotation="6d"``: ``(B, 9)`` = position (3) + the continuous 6D rotation
  representation of Zhou et al. 2019 (the first two columns of R, unnormalised);
  :func:`rotation_6d_to_matrix` turns it into ``(B, 3, 3)``.

``output_dim`` of a network tells which. Input normalisation happens inside the
networks (documented per class), so callers always feed metres.
"""

from __future__ import annotations

import math
from typing import Any

import torch
import torch.nn.functional as F
from torch import nn

from shared.errors import InvalidInput

IMAGE_SIZE = 200
Z_TARGET_M = 0.42
ROTATIONS = ("rpy", "6d")

# TensorFlow LRN parameters of the paper (as in the TF CIFAR-10 network).
TF_LRN_DEPTH_RADIUS = 4
TF_LRN_ALPHA = 0.001 / 9.0
TF_LRN_BETA = 0.75
TF_LRN_BIAS = 1.0


def _output_dim(rotation: str) -> int:
    if rotation not in ROTATIONS:
        raise InvalidInput(f"unknown rotation output {rotation!r}; choose one of {', '.join(ROTATIONS)}")
    return 6 if rotation == "rpy" else 9


def tf_local_response_norm(
    depth_radius: int = TF_LRN_DEPTH_RADIUS,
    alpha: float = TF_LRN_ALPHA,
    beta: float = TF_LRN_BETA,
    bias: float = TF_LRN_BIAS,
) -> nn.LocalResponseNorm:
    """TensorFlow's ``tf.nn.lrn`` as a torch module.

    TF: ``b = a / (bias + alpha * sum_{window 2r+1} a^2) ** beta``. torch's
    ``LocalResponseNorm(size, alpha, beta, k)`` divides ``alpha`` by ``size``,
    so the torch alpha is ``alpha * (2r + 1)``.
    """
    size = 2 * depth_radius + 1
    return nn.LocalResponseNorm(size=size, alpha=alpha * size, beta=beta, k=bias)


class TFSamePool(nn.Module):
    """Max pooling ``kernel`` x ``kernel``, ``stride``, with TensorFlow 'SAME' padding.

    TF pads ``max((ceil(n/s) - 1) * s + k - n, 0)`` in total, the smaller half
    before, and the padding never wins the max. (200 -> 100 -> 50 for k 3, s 2.)
    """

    def __init__(self, kernel: int = 3, stride: int = 2):
        super().__init__()
        self.kernel = kernel
        self.stride = stride

    def _pads(self, n: int) -> tuple[int, int]:
        out = -(-n // self.stride)
        total = max((out - 1) * self.stride + self.kernel - n, 0)
        return total // 2, total - total // 2

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        top, bottom = self._pads(x.shape[-2])
        left, right = self._pads(x.shape[-1])
        x = F.pad(x, (left, right, top, bottom), value=float("-inf"))
        return F.max_pool2d(x, self.kernel, self.stride)


class PaperNet(nn.Module):
    """The paper's DCNN: about 61.6 M parameters (the paper: "approximately 61.5 million").

    conv 5x5/1 64 'SAME' + ReLU -> maxpool 3x3/2 'SAME' -> LRN -> conv 5x5/1 64 + ReLU
    -> maxpool 3x3/2 -> LRN -> FC 384 + ReLU -> FC 192 + ReLU -> linear 6 (or 9 with
    ``rotation="6d"``). Input ``(B, 1, 200, 200)`` float metres, fed unnormalised as in
    the paper (``normalize=True`` centres valid pixels on 0.42 m and scales by 10 instead).
    """

    def __init__(self, rotation: str = "rpy", image_size: int = IMAGE_SIZE, normalize: bool = False):
        super().__init__()
        self.rotation = rotation
        self.output_dim = _output_dim(rotation)
        self.image_size = image_size
        self.normalize = normalize
        self.conv1 = nn.Conv2d(1, 64, 5, stride=1, padding=2)
        self.pool1 = TFSamePool(3, 2)
        self.norm1 = tf_local_response_norm()
        self.conv2 = nn.Conv2d(64, 64, 5, stride=1, padding=2)
        self.pool2 = TFSamePool(3, 2)
        self.norm2 = tf_local_response_norm()
        side = math.ceil(math.ceil(image_size / 2) / 2)  # two "SAME" stride-2 pools
        self.fc1 = nn.Linear(64 * side * side, 384)
        self.fc2 = nn.Linear(384, 192)
        self.out = nn.Linear(192, self.output_dim)

    def forward(self, depth: torch.Tensor) -> torch.Tensor:
        """``depth`` (B, 1, H, W) or (B, H, W) float metres -> (B, output_dim)."""
        x = depth.unsqueeze(1) if depth.dim() == 3 else depth
        if self.normalize:
            x = torch.where(x > 0, (x - Z_TARGET_M) * 10.0, torch.zeros_like(x))
        x = self.norm1(self.pool1(F.relu(self.conv1(x))))
        x = self.norm2(self.pool2(F.relu(self.conv2(x))))
        x = torch.flatten(x, 1)
        x = F.relu(self.fc1(x))
        x = F.relu(self.fc2(x))
        return self.out(x)


def _conv_bn(cin: int, cout: int, kernel: int, stride: int) -> nn.Sequential:
    return nn.Sequential(
        nn.Conv2d(cin, cout, kernel, stride=stride, padding=kernel // 2, bias=False),
        nn.BatchNorm2d(cout),
        nn.ReLU(inplace=True),
    )


class LiteNet(nn.Module):
    """CPU-fast grasp regressor (about 1.0 M parameters with the defaults, ~3 ms per image on 2 cores).

    Input normalisation inside the net: two channels, ``(depth - 0.42) * 10`` on
    valid pixels (0 elsewhere) and the validity mask, plus two fixed coordinate
    channels (pixel x and y in [-1, 1], "CoordConv"). Trunk: strided 3x3 conv +
    BatchNorm + ReLU stages (the first 5x5), halving the resolution five times
    (200 -> 7 px), with a stride-1 conv at 50, 25 and 13 px. Head: a 1x1 conv to
    ``reduce`` channels, flattened (the 7 x 7 layout is kept: global pooling alone
    trained much slower, since the position must be regressed), FC ``hidden`` ->
    linear 6 (or 9 with ``rotation="6d"``).
    """

    coords: torch.Tensor  # (1, 2, H, W) buffer: pixel x and y in [-1, 1]

    def __init__(
        self,
        rotation: str = "rpy",
        width: int = 32,
        hidden: int = 256,
        reduce: int = 32,
        image_size: int = IMAGE_SIZE,
    ):
        super().__init__()
        self.rotation = rotation
        self.output_dim = _output_dim(rotation)
        self.image_size = image_size
        if width < 4 or reduce < 1 or hidden < 1:
            raise InvalidInput(
                f"LiteNet needs width >= 4, reduce >= 1, hidden >= 1; got {width}, {reduce}, {hidden}"
            )
        w = width
        lin = torch.linspace(-1, 1, image_size)
        ys, xs = torch.meshgrid(lin, lin, indexing="ij")
        self.register_buffer("coords", torch.stack([xs, ys])[None], persistent=False)
        self.trunk = nn.Sequential(
            _conv_bn(4, w // 2, 5, 2),  # 100
            _conv_bn(w // 2, w, 3, 2),  # 50
            _conv_bn(w, w, 3, 1),
            _conv_bn(w, 2 * w, 3, 2),  # 25
            _conv_bn(2 * w, 2 * w, 3, 1),
            _conv_bn(2 * w, 4 * w, 3, 2),  # 13
            _conv_bn(4 * w, 4 * w, 3, 1),
            _conv_bn(4 * w, 8 * w, 3, 2),  # 7
            _conv_bn(8 * w, reduce, 1, 1),
        )
        side = image_size
        for _ in range(5):
            side = math.ceil(side / 2)
        self.head = nn.Sequential(
            nn.Linear(reduce * side * side, hidden),
            nn.ReLU(inplace=True),
            nn.Linear(hidden, self.output_dim),
        )

    def forward(self, depth: torch.Tensor) -> torch.Tensor:
        """``depth`` (B, 1, H, W) or (B, H, W) float metres -> (B, output_dim)."""
        x = depth.unsqueeze(1) if depth.dim() == 3 else depth
        valid = (x > 0).to(x.dtype)
        x = torch.cat([(x - Z_TARGET_M) * 10.0 * valid, valid, self.coords.expand(x.shape[0], -1, -1, -1)], 1)
        return self.head(torch.flatten(self.trunk(x), 1))


NETS: dict[str, type[nn.Module]] = {"paper": PaperNet, "lite": LiteNet}


def build_net(arch: str, **kw: Any) -> nn.Module:
    """Network ``arch`` ("paper" or "lite") built with keyword arguments ``kw``."""
    if arch not in NETS:
        raise InvalidInput(f"unknown architecture {arch!r}; choose one of {', '.join(NETS)}")
    try:
        return NETS[arch](**kw)
    except TypeError as exc:
        raise InvalidInput(f"bad arguments for the {arch} network: {exc}") from None


def count_parameters(net: nn.Module) -> int:
    """Number of trainable parameters of ``net``."""
    return sum(p.numel() for p in net.parameters() if p.requires_grad)


def set_output_bias(net: nn.Module, mean_output: torch.Tensor) -> None:
    """Start the last linear layer at zero weights and ``mean_output`` (output_dim,) as its bias.

    The network then predicts the mean training grasp from its first step, which
    removes the long initial phase of learning the label offset (z is about 0.42 m).
    """
    last = [m for m in net.modules() if isinstance(m, nn.Linear)][-1]
    with torch.no_grad():
        last.weight.mul_(0.01)
        last.bias.copy_(mean_output.to(last.bias))


def rotation_6d_to_matrix(d6: torch.Tensor) -> torch.Tensor:
    """Zhou et al. 2019: (B, 6) = two unnormalised columns -> (B, 3, 3) rotation (Gram-Schmidt)."""
    a1, a2 = d6[..., :3], d6[..., 3:6]
    b1 = F.normalize(a1, dim=-1)
    b2 = F.normalize(a2 - (b1 * a2).sum(-1, keepdim=True) * b1, dim=-1)
    b3 = torch.cross(b1, b2, dim=-1)
    return torch.stack([b1, b2, b3], dim=-1)


def matrix_to_rotation_6d(R: torch.Tensor) -> torch.Tensor:
    """(B, 3, 3) rotation -> (B, 6): its first two columns."""
    return torch.cat([R[..., :, 0], R[..., :, 1]], dim=-1)


def rpy_to_matrix(rpy: torch.Tensor) -> torch.Tensor:
    """(B, 3) roll-pitch-yaw radians, extrinsic X-Y-Z -> (B, 3, 3) ``Rz(yaw) Ry(pitch) Rx(roll)``."""
    r, p, y = rpy[..., 0], rpy[..., 1], rpy[..., 2]
    cr, sr, cp, sp, cy, sy = (
        torch.cos(r),
        torch.sin(r),
        torch.cos(p),
        torch.sin(p),
        torch.cos(y),
        torch.sin(y),
    )
    row0 = torch.stack([cy * cp, cy * sp * sr - sy * cr, cy * sp * cr + sy * sr], -1)
    row1 = torch.stack([sy * cp, sy * sp * sr + cy * cr, sy * sp * cr - cy * sr], -1)
    row2 = torch.stack([-sp, cp * sr, cp * cr], -1)
    return torch.stack([row0, row1, row2], dim=-2)


def matrix_to_rpy(R: torch.Tensor) -> torch.Tensor:
    """(B, 3, 3) -> (B, 3) roll-pitch-yaw (extrinsic X-Y-Z), pitch in [-pi/2, pi/2]."""
    pitch = torch.asin(torch.clamp(-R[..., 2, 0], -1.0, 1.0))
    roll = torch.atan2(R[..., 2, 1], R[..., 2, 2])
    yaw = torch.atan2(R[..., 1, 0], R[..., 0, 0])
    return torch.stack([roll, pitch, yaw], -1)


def output_to_grasp(output: torch.Tensor, rotation: str) -> torch.Tensor:
    """Network output (B, 6 or 9) -> (B, 6) grasp ``(x, y, z, roll, pitch, yaw)``."""
    if rotation == "rpy":
        return output
    return torch.cat([output[..., :3], matrix_to_rpy(rotation_6d_to_matrix(output[..., 3:9]))], -1)


def grasp_to_target(grasp: torch.Tensor, rotation: str) -> torch.Tensor:
    """(B, 6) grasp labels -> the regression target of a ``rotation`` network (B, 6 or 9)."""
    if rotation == "rpy":
        return grasp
    return torch.cat([grasp[..., :3], matrix_to_rotation_6d(rpy_to_matrix(grasp[..., 3:6]))], -1)
