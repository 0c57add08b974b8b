"""Typed, frozen configuration of grasp evaluation (closing, contacts, wrench-space quality)."""

from __future__ import annotations

from pydantic import BaseModel, ConfigDict, Field


class EvalConfig(BaseModel):
    """How a grasp is closed and scored. Lengths in metres.

    Closing: each finger's closing fraction is stepped in ``coarse_steps`` equal steps until its
    links collide with the object, then bisected ``bisection_steps`` times (fcl collision tests).
    Contacts: a pad point whose gap to the object surface is at most ``contact_distance`` touches;
    each pad is sampled with a ``pad_grid`` x ``pad_grid`` grid of rays plus the mesh vertices inside
    the pad's contact prism, and its touching area is kept as at most ``max_patch_points`` extreme
    points (its polygon corners for a flat patch: the wrench hull of a flat patch with one normal is
    the hull of its corners' wrenches).
    Quality: Ferrari-Canny L1 with ``mu`` and ``num_edges`` (textbook cone), torque scale
    ``1 / max_radius`` unless ``torque_scale`` is set; optional soft-finger torsional friction
    ``soft_gamma``; the object wrench space for the normalised quality uses ``ows_samples`` surface
    points.
    """

    model_config = ConfigDict(frozen=True, extra="forbid")

    coarse_steps: int = Field(8, ge=1, le=200)
    bisection_steps: int = Field(6, ge=0, le=30)
    contact_distance: float = Field(0.001, gt=0, le=0.02)
    pad_grid: int = Field(5, ge=2, le=20)
    max_patch_points: int = Field(4, ge=1, le=16)
    mu: float = Field(0.35, ge=0, le=5)
    num_edges: int = Field(8, ge=3, le=64)
    torque_scale: float | None = Field(None, gt=0)
    soft_gamma: float | None = Field(None, gt=0)
    ows_samples: int = Field(300, ge=10, le=5000)

    def torque_scale_for(self, max_radius: float) -> tuple[float, str]:
        """``(torque_scale (1/m), name)`` used for an object of ``max_radius`` metres."""
        if self.torque_scale is not None:
            return float(self.torque_scale), "fixed"
        return 1.0 / float(max_radius), "1/max_radius"
