"""A planned grasp: GCP pose in the object frame, quality, force closure, contacts, planner metadata."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np

from shared.grasping.contacts import Contacts
from shared.typed import ArrayF


@dataclass(frozen=True)
class Grasp:
    """``pose``: ``T_obj_gcp`` (4, 4), metres; ``quality``: L1 epsilon (torque scale named in ``meta``);
    ``quality_normalized``: epsilon over the object wrench space's; ``contacts`` in the object frame."""

    pose: ArrayF
    quality: float
    quality_normalized: float
    force_closure: bool
    contacts: Contacts
    meta: dict[str, Any] = field(default_factory=dict)

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready dict: pose (4x4 list), quality, quality_normalized, force_closure, contacts, meta."""
        return {
            "pose": [[round(float(v), 9) for v in row] for row in self.pose],
            "quality": float(self.quality),
            "quality_normalized": float(self.quality_normalized),
            "force_closure": bool(self.force_closure),
            "contacts": self.contacts.to_list(),
            "meta": self.meta,
        }

    @classmethod
    def from_dict(cls, data: dict[str, Any]) -> Grasp:
        return cls(
            pose=np.asarray(data["pose"], dtype=float),
            quality=float(data["quality"]),
            quality_normalized=float(data.get("quality_normalized", 0.0)),
            force_closure=bool(data["force_closure"]),
            contacts=Contacts.from_list(data.get("contacts", [])),
            meta=dict(data.get("meta", {})),
        )
