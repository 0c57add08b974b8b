"""Optional depth-sensor noise for sim-to-real (all off by default, so the paper setting is reproducible).

* axial: Gaussian noise along the ray, Kinect model (Nguyen, Izadi, Lovell 2012)
  ``sigma_z = 0.0012 + 0.0019 (z - 0.4)^2`` metres;
* quantisation: depth rounded to a step (metres);
* dropout: each valid pixel becomes invalid (0) with a probability;
* edge dropout: pixels next to a depth discontinuity (> ``edge_threshold`` m, background included) become
  invalid with a probability.
"""

from __future__ import annotations

import numpy as np
from pydantic import BaseModel, ConfigDict, Field


class NoiseConfig(BaseModel):
    """Depth noise model; the default adds no noise."""

    model_config = ConfigDict(frozen=True, extra="forbid")

    axial: bool = False
    quantization: float = Field(0.0, ge=0, description="depth step in metres, 0 = off")
    dropout: float = Field(0.0, ge=0, le=1, description="per-pixel dropout probability")
    edge_dropout: float = Field(0.0, ge=0, le=1, description="dropout probability of edge pixels")
    edge_threshold: float = Field(0.01, gt=0, description="depth jump (m) that makes an edge")

    @property
    def enabled(self) -> bool:
        return self.axial or self.quantization > 0 or self.dropout > 0 or self.edge_dropout > 0


#: the Kinect-like sensor preset (``depthgrasp generate --noise``, ``POST /datasets`` ``noise``, the training
#: augmentation's default): axial noise, 1 mm steps, 1 % dropout, 30 % edge dropout
KINECT_NOISE = NoiseConfig(axial=True, quantization=0.001, dropout=0.01, edge_dropout=0.3)


def kinect_axial_sigma(z: np.ndarray) -> np.ndarray:
    """Axial noise standard deviation (metres) at depth ``z`` (metres), Nguyen et al. 2012."""
    z = np.asarray(z, dtype=float)
    return 0.0012 + 0.0019 * (z - 0.4) ** 2


def edge_mask(depth: np.ndarray, threshold: float) -> np.ndarray:
    """(H, W) bool: valid pixels with a 4-neighbour that is invalid or differs by more than ``threshold``."""
    d = np.asarray(depth, dtype=float)
    pad = np.pad(d, 1, mode="edge")
    centre = pad[1:-1, 1:-1]
    jump = np.zeros(d.shape, dtype=bool)
    for nb in (pad[:-2, 1:-1], pad[2:, 1:-1], pad[1:-1, :-2], pad[1:-1, 2:]):
        jump |= (np.abs(nb - centre) > threshold) | (nb <= 0)
    return jump & (d > 0)


def apply_noise(depth: np.ndarray, config: NoiseConfig, rng: np.random.Generator) -> np.ndarray:
    """Noisy copy of ``depth`` (H, W) float32 metres (0 = invalid); invalid pixels stay 0."""
    out = np.array(depth, dtype=np.float32, copy=True)
    if not config.enabled:
        return out
    valid = out > 0
    if config.edge_dropout > 0:
        edges = edge_mask(out, config.edge_threshold)
        out[edges & (rng.random(out.shape) < config.edge_dropout)] = 0.0
    if config.axial:
        z = out[valid]
        out[valid] = z + rng.standard_normal(z.shape) * kinect_axial_sigma(z)
    if config.quantization > 0:
        out[valid] = np.round(out[valid] / config.quantization) * config.quantization
    if config.dropout > 0:
        out[rng.random(out.shape) < config.dropout] = 0.0
    out[~valid] = 0.0
    out[out < 0] = 0.0
    return out
