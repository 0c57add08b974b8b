"""Grasp-aligned depth crops and the grasp-quality network (after Dex-Net 2.0's GQ-CNN).

A candidate is a GCP pose ``T`` (4, 4) in the network camera's optical frame (metres; the camera of the
Z-compensated network input, :func:`shared.inference.pipeline.network_camera`). Its crop is a ``size`` x
``size`` window of the depth image centred on the GCP's pixel, ``2 * half_width_m`` wide at the GCP's depth,
rotated so that the crop's x axis is the image projection of the closing axis (GCP y). Channels: depth
relative to the GCP (``(d - z_gcp) / depth_scale_m``, clipped to +-2; invalid pixels 2), the valid mask and
the surface slopes along and across the closing axis (:func:`depth_slopes`). Depth is interpolated
bilinearly with normalised weights, so invalid pixels never blend into valid ones.
The network also sees the grasp's rotation in the crop frame (GCP y and z axes, 6 numbers) and its depth
offset from the Z-compensation target (1 number), and outputs one logit of P(force closure after AVPP).
Without autograd (inference, validation) the forward pass gives the same logits, bit for bit, faster on
the CPU (:meth:`QualityNet._conv_no_grad`); training runs the plain layers.
"""

from __future__ import annotations

import copy
import threading
from dataclasses import asdict, dataclass

import torch
from torch import nn
from torch.nn import functional as F

from shared.inference.zcomp import Z_TARGET_M as Z_TARGET

_ONEDNN_BUILD = threading.Lock()
CHANNELS = 4  # relative depth, valid mask, slope along the closing axis, slope across it


@dataclass(frozen=True)
class CropConfig:
    """Crop geometry: ``size`` pixels square, ``half_width_m`` metres at the GCP depth, depth scale (m)."""

    size: int = 24
    half_width_m: float = 0.06
    depth_scale_m: float = 0.04

    def to_dict(self) -> dict:
        return asdict(self)


def crop_frames(poses: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
    """In-image angle (N,) rad of the closing axis and the rotation (N, 3, 3) in the crop frame."""
    psi = torch.atan2(poses[:, 1, 1], poses[:, 0, 1] + 1e-12)
    c, s = torch.cos(psi), torch.sin(psi)
    Rz = torch.zeros(len(psi), 3, 3, dtype=poses.dtype, device=poses.device)
    Rz[:, 0, 0], Rz[:, 0, 1], Rz[:, 1, 0], Rz[:, 1, 1], Rz[:, 2, 2] = c, s, -s, c, 1.0
    return psi, Rz @ poses[:, :3, :3]


def grasp_crops(images: torch.Tensor, poses: torch.Tensor, fx: float, fy: float, cx: float, cy: float,
                crop: CropConfig = CropConfig(), image_index: torch.Tensor | None = None
                ) -> tuple[torch.Tensor, torch.Tensor]:
    """Crops (N, 4, S, S) and grasp features (N, 7) of candidates ``poses`` (N, 4, 4).

    ``images``: (V, H, W) float32 metres (0 = invalid), or (H, W) for one image; ``image_index`` (N,) the
    image each candidate is seen in (None: all in image 0); intrinsics of the images in pixels. Each image
    is sampled once for all its candidates, so the cost grows with the crop pixels, not the image size.
    """
    images = images[None] if images.ndim == 2 else images
    _, h, w = images.shape
    n = len(poses)
    p = poses[:, :3, 3]
    z = p[:, 2].clamp(min=1e-3)
    u, v = fx * p[:, 0] / z + cx, fy * p[:, 1] / z + cy
    psi, R_crop = crop_frames(poses)
    r_u, r_v = crop.half_width_m * fx / z, crop.half_width_m * fy / z
    c, s = torch.cos(psi), torch.sin(psi)
    theta = torch.stack([r_u * c * 2 / w, -r_u * s * 2 / w, (u + 0.5) * 2 / w - 1,
                         r_v * s * 2 / h, r_v * c * 2 / h, (v + 0.5) * 2 / h - 1], dim=1)
    theta = theta.view(n, 2, 3).to(images.dtype)
    grid = F.affine_grid(theta, [n, 1, crop.size, crop.size], align_corners=False)
    both = _sample_per_image(images, grid, image_index)
    weight = both[:, 1:2]
    ok = weight > 0.5
    out = torch.empty(n, CHANNELS, crop.size, crop.size, dtype=images.dtype, device=images.device)
    valid = out[:, 1:2].copy_(ok)
    d = both[:, 0:1] / weight.clamp(min=1e-6)  # normalised interpolation: invalid pixels do not bleed in
    # (d - z) / scale clipped to +-2, invalid pixels 2 (in place in the output's channel 0)
    rel = torch.sub(d, z[:, None, None, None], out=out[:, 0:1])
    rel.div_(crop.depth_scale_m).clamp_(-2.0, 2.0).masked_fill_(~ok, 2.0)
    depth_slopes(d, valid, 2 * crop.half_width_m / crop.size, out=out[:, 2:4])
    feats = torch.cat([R_crop[:, :, 1], R_crop[:, :, 2], ((z - Z_TARGET) / crop.depth_scale_m)[:, None]], 1)
    return out, feats


def _sample_per_image(images: torch.Tensor, grid: torch.Tensor, image_index: torch.Tensor | None
                      ) -> torch.Tensor:
    """Bilinear samples (N, 2, S, S) of ``depth * valid`` and ``valid`` at ``grid`` (N, S, S, 2), each
    candidate from its image (one ``grid_sample`` per image over all of its candidates' grids)."""
    n, size = grid.shape[0], grid.shape[1]
    if image_index is None:  # every candidate in image 0: one grid_sample, no gathering and scattering
        valid_px = (images[0] > 0).to(images.dtype)
        src = torch.stack([images[0] * valid_px, valid_px])[None]
        sampled = F.grid_sample(src, grid.reshape(1, n * size, size, 2), mode="bilinear",
                                padding_mode="zeros", align_corners=False)
        return sampled[0].reshape(2, n, size, size).transpose(0, 1)
    index = image_index.long()
    out = torch.empty(n, 2, size, size, dtype=images.dtype, device=images.device)
    for i in torch.unique(index).tolist():
        sel = torch.nonzero(index == i)[:, 0]
        valid_px = (images[i] > 0).to(images.dtype)
        src = torch.stack([images[i] * valid_px, valid_px])[None]
        g = grid[sel].reshape(1, len(sel) * size, size, 2)
        sampled = F.grid_sample(src, g, mode="bilinear", padding_mode="zeros", align_corners=False)
        out[sel] = sampled[0].reshape(2, len(sel), size, size).transpose(0, 1)
    return out


def depth_slopes(d: torch.Tensor, valid: torch.Tensor, cell_m: float, limit: float = 3.0,
                 out: torch.Tensor | None = None) -> torch.Tensor:
    """Surface slopes (N, 2, S, S) ``dz/dx, dz/dy`` (central differences over ``cell_m`` metre cells, in the
    crop frame; x = closing axis) of crop depths ``d`` (N, 1, S, S) m; 0 where a neighbour is invalid.
    ``out``: an (N, 2, S, S) tensor (or view) to write them into (the same values)."""
    pad_d, pad_v = F.pad(d, (1, 1, 1, 1), mode="replicate"), F.pad(valid, (1, 1, 1, 1))
    out = torch.empty(len(d), 2, *d.shape[2:], dtype=d.dtype, device=d.device) if out is None else out
    gx = torch.sub(pad_d[:, :, 1:-1, 2:], pad_d[:, :, 1:-1, :-2], out=out[:, 0:1]).div_(2 * cell_m)
    gy = torch.sub(pad_d[:, :, 2:, 1:-1], pad_d[:, :, :-2, 1:-1], out=out[:, 1:2]).div_(2 * cell_m)
    gx.mul_(pad_v[:, :, 1:-1, 2:] * pad_v[:, :, 1:-1, :-2] * valid).clamp_(-limit, limit)
    gy.mul_(pad_v[:, :, 2:, 1:-1] * pad_v[:, :, :-2, 1:-1] * valid).clamp_(-limit, limit)
    return out


class QualityNet(nn.Module):
    """Crop (N, 4, S, S) + features (N, 7) -> logit (N,) of force closure after AVPP."""

    def __init__(self, crop: CropConfig = CropConfig(), width: int = 16):
        super().__init__()
        self.crop = crop
        self.conv = nn.Sequential(
            nn.Conv2d(CHANNELS, width, 5, stride=2, padding=2), nn.ReLU(),
            nn.Conv2d(width, 2 * width, 3, padding=1), nn.ReLU(), nn.MaxPool2d(2),
            nn.Conv2d(2 * width, 2 * width, 3, padding=1), nn.ReLU(), nn.MaxPool2d(2),
        )
        cells = 2 * width * (crop.size // 8) ** 2
        self.head = nn.Sequential(nn.Linear(cells + 7, 128), nn.ReLU(), nn.Linear(128, 1))
        self.width = width

    def forward(self, crops: torch.Tensor, feats: torch.Tensor) -> torch.Tensor:
        return self.head_logits(self.features(crops), feats)

    def features(self, crops: torch.Tensor) -> torch.Tensor:
        """The conv layers' output (N, 2 * width * (size // 8) ** 2) of crops (N, 4, S, S), flattened."""
        x = self.conv(crops) if torch.is_grad_enabled() else self._conv_no_grad(crops)
        return x.flatten(1)

    def head_logits(self, features: torch.Tensor, feats: torch.Tensor) -> torch.Tensor:
        """Logits (N,) from :meth:`features` (N, cells) and the grasp features (N, 7)."""
        return self.head(torch.cat([features, feats], dim=1))[:, 0]

    def rows_independent(self) -> bool:
        """Whether :meth:`features` of float32 CPU crops (N, 4, S, S), N > 1, without autograd, gives each
        crop the same values bit for bit whatever other crops share its batch (its size and order): true
        on the oneDNN path (each output from its own crop in a fixed order; checked on random subsets and
        on 2 threads in tests/unit/test_ranking_fast.py). A single crop takes ATen's kernels instead (not
        the same last bits): run it as a batch of two. The head is not row-independent (its matrix product
        depends on the batch size in the last bits), so it always runs on the batch the caller asks for."""
        return bool(not torch.is_grad_enabled() and torch.backends.mkldnn.is_available()
                    and torch.backends.mkldnn.enabled and _onednn_layers_supported(self.conv))

    def _conv_no_grad(self, crops: torch.Tensor) -> torch.Tensor:
        """``self.conv(crops)`` without autograd, the same values bit for bit, faster on the CPU.

        A batch of more than one float32 CPU crop, which ATen convolves with oneDNN, runs through a oneDNN
        copy of the layers (:func:`torch.utils.mkldnn.to_mkldnn`, same kernels) with its tensors kept in
        oneDNN's layout between the layers instead of reordered at every one, and pools before its ReLU
        (they commute); anything else takes :func:`_conv_inference`. The copy follows the weights: it is
        rebuilt whenever a parameter changed (its version counter) or was replaced."""
        if not (len(crops) > 1 and crops.dtype == torch.float32 and crops.device.type == "cpu"
                and self.rows_independent()):
            return _conv_inference(self.conv, crops)
        key = tuple((p.data_ptr(), p._version) for p in self.conv.parameters())
        cached = self.__dict__.get("_onednn")  # not a registered submodule: the state dict is unchanged
        if cached is None or cached[0] != key:
            with _ONEDNN_BUILD:  # one build at a time: TorchScript cannot compile a class in two threads
                cached = self.__dict__.get("_onednn")
                if cached is None or cached[0] != key:
                    from torch.utils import mkldnn

                    cached = (key, list(mkldnn.to_mkldnn(copy.deepcopy(self.conv)).eval()))
                    self.__dict__["_onednn"] = cached
        return _onednn_forward(cached[1], crops.to_mkldnn()).to_dense()

    def score(self, depth: torch.Tensor, poses: torch.Tensor, intrinsics: tuple[float, float, float, float]
              ) -> torch.Tensor:
        """Logits (N,) of ``poses`` (N, 4, 4) on one ``depth`` (H, W) m."""
        crops, feats = grasp_crops(depth, poses, *intrinsics, crop=self.crop)
        return self(crops, feats)


def _is_pool2(layer) -> bool:
    """A plain 2 x 2 max-pool with stride 2 (what :func:`_pool2` computes)."""
    def pair(x):
        return (x, x) if isinstance(x, int) else tuple(x)

    return (isinstance(layer, nn.MaxPool2d) and pair(layer.kernel_size) == (2, 2)
            and pair(layer.stride or layer.kernel_size) == (2, 2) and pair(layer.padding) == (0, 0)
            and pair(layer.dilation) == (1, 1) and not layer.ceil_mode)


def _pool2(x: torch.Tensor) -> torch.Tensor:
    """``max_pool2d(x, 2)`` of (N, C, H, W) as the maximum of its four strided quarters: the same values
    (a maximum is exact), many times faster on the CPU for the small maps here than ATen's kernel."""
    h, w = x.shape[-2] // 2 * 2, x.shape[-1] // 2 * 2
    x = x[..., :h, :w]
    return torch.maximum(torch.maximum(x[..., 0::2, 0::2], x[..., 0::2, 1::2]),
                         torch.maximum(x[..., 1::2, 0::2], x[..., 1::2, 1::2]))


def _conv_inference(layers: nn.Sequential, x: torch.Tensor) -> torch.Tensor:
    """``layers(x)`` without autograd, bit for bit: 2 x 2 max-pools by :func:`_pool2`, and a ReLU
    followed by such a pool computed after it (ReLU and max commute), on a quarter of the values."""
    mods = list(layers)
    i = 0
    while i < len(mods):
        layer, nxt = mods[i], mods[i + 1] if i + 1 < len(mods) else None
        if isinstance(layer, nn.ReLU) and _is_pool2(nxt):
            x, i = torch.relu(_pool2(x)), i + 2
        elif _is_pool2(layer):
            x, i = _pool2(x), i + 1
        else:
            x, i = layer(x), i + 1
    return x


def _onednn_layers_supported(layers: nn.Sequential) -> bool:
    """Only convolutions, ReLUs and plain 2 x 2 max-pools (what :func:`_onednn_forward` runs)."""
    return all((isinstance(m, nn.Conv2d) and m.padding_mode == "zeros") or isinstance(m, nn.ReLU)
               or _is_pool2(m) for m in layers)


def _onednn_forward(mods: list, x: torch.Tensor) -> torch.Tensor:
    """The oneDNN copy of the layers on a oneDNN tensor; a ReLU followed by a max-pool runs after it."""
    i = 0
    while i < len(mods):
        layer, nxt = mods[i], mods[i + 1] if i + 1 < len(mods) else None
        if isinstance(layer, nn.ReLU) and _is_pool2(nxt):
            x, i = torch.relu(F.max_pool2d(x, 2)), i + 2
        elif _is_pool2(layer):
            x, i = F.max_pool2d(x, 2), i + 1
        elif isinstance(layer, nn.ReLU):
            x, i = torch.relu(x), i + 1
        else:
            x, i = layer(x), i + 1
    return x


def flip_jaws(poses: torch.Tensor) -> torch.Tensor:
    """The same parallel-jaw grasps turned by pi about the approach axis (GCP x, y -> -x, -y)."""
    out = poses.clone()
    out[:, :3, 0:2] = -out[:, :3, 0:2]
    return out

