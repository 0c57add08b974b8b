"""Camera intrinsics of an upload: ``fx, fy, cx, cy`` or a ROS ``K``, checked against the image size."""

from __future__ import annotations

import json
import math
from collections.abc import Sequence
from typing import cast

import numpy as np

from shared.errors import InvalidInput
from shared.geometry.camera import CameraIntrinsics

MIN_FOCAL_PX = 1e-2
MAX_FOCAL_PX = 1e6


MAX_LIST_NESTING = 2  # [[row], [row], ...] at most


def _nesting(text: str) -> int:
    """Deepest ``[`` nesting in ``text`` (no parsing, so no recursion on hostile input)."""
    depth = deepest = 0
    for ch in text:
        if ch == "[":
            depth += 1
            deepest = max(deepest, depth)
        elif ch == "]":
            depth -= 1
    return deepest


def parse_numbers(text: str | Sequence[float] | None, count: int, name: str) -> np.ndarray | None:
    """Parse ``count`` finite numbers from a JSON list or a comma / space separated string."""
    if text is None:
        return None
    if isinstance(text, str):
        stripped = text.strip()
        if not stripped:
            return None
        if _nesting(stripped) > MAX_LIST_NESTING:
            raise InvalidInput(f"{name} must be {count} numbers: a flat list or rows of numbers, "
                               f"not lists nested {_nesting(stripped)} deep")
        try:
            values = json.loads(stripped) if stripped.startswith("[") else stripped.replace(",", " ").split()
            arr = np.asarray(values, dtype=float).ravel()
        except (ValueError, TypeError, RecursionError):
            raise InvalidInput(
                f"{name} must be {count} numbers (JSON list or comma separated), got {text!r}"
            ) from None
    else:
        try:
            arr = np.asarray(text, dtype=float).ravel()
        except (ValueError, TypeError):
            raise InvalidInput(f"{name} must be {count} numbers") from None
    if arr.size != count:
        raise InvalidInput(f"{name} must be {count} numbers (row-major), got {arr.size}")
    if not np.isfinite(arr).all():
        raise InvalidInput(f"{name} must hold finite numbers")
    return arr


def intrinsics_for_image(
    width: int,
    height: int,
    fx: float | None = None,
    fy: float | None = None,
    cx: float | None = None,
    cy: float | None = None,
    K: str | Sequence[float] | None = None,
) -> CameraIntrinsics:
    """Build the intrinsics of a ``width`` x ``height`` depth image (pixels).

    Either all of ``fx, fy, cx, cy`` (pixels) or ``K`` (9 numbers, row-major 3 x 3,
    ROS ``camera_info.K``) must be given, not both. The principal point must lie
    inside the image (a point outside it means the intrinsics belong to another
    resolution) and ``K`` must have the pinhole form ``[[fx,0,cx],[0,fy,cy],[0,0,1]]``.
    """
    K_arr = parse_numbers(K, 9, "K")
    singles = {"fx": fx, "fy": fy, "cx": cx, "cy": cy}
    given = [k for k, v in singles.items() if v is not None]
    if K_arr is not None:
        if given:
            raise InvalidInput(f"give either K or fx, fy, cx, cy, not both (got K and {', '.join(given)})")
        M = K_arr.reshape(3, 3)
        if abs(M[1, 0]) > 1e-9 or abs(M[2, 0]) > 1e-9 or abs(M[2, 1]) > 1e-9 or abs(M[2, 2] - 1) > 1e-9:
            raise InvalidInput(f"K must be [[fx, 0, cx], [0, fy, cy], [0, 0, 1]] row-major, got {M.tolist()}")
        if abs(M[0, 1]) > 1e-9:
            raise InvalidInput("K has a non-zero skew term K[0][1]; only zero-skew pinhole cameras work")
        fx, fy, cx, cy = float(M[0, 0]), float(M[1, 1]), float(M[0, 2]), float(M[1, 2])
    elif len(given) != 4:
        missing = [k for k in singles if singles[k] is None]
        raise InvalidInput(
            f"camera intrinsics missing: give fx, fy, cx, cy (pixels) or K; missing {', '.join(missing)}"
        )
    # all four are numbers from here on (from K, or all given)
    fx, fy, cx, cy = cast(float, fx), cast(float, fy), cast(float, cx), cast(float, cy)
    for name, value in (("fx", fx), ("fy", fy), ("cx", cx), ("cy", cy)):
        if not math.isfinite(value):
            raise InvalidInput(f"camera {name} must be a finite number, got {value}")
    for name, value in (("fx", fx), ("fy", fy)):
        if value <= 0:
            raise InvalidInput(f"focal length {name} must be positive (pixels), got {value}")
        if not MIN_FOCAL_PX <= value <= MAX_FOCAL_PX:
            raise InvalidInput(
                f"focal length {name} = {value} px is outside [{MIN_FOCAL_PX:g}, {MAX_FOCAL_PX:g}]"
            )
    if not (-0.5 <= cx <= width - 0.5) or not (-0.5 <= cy <= height - 0.5):
        raise InvalidInput(
            f"principal point (cx={cx}, cy={cy}) lies outside the {width} x {height} depth image: "
            "the intrinsics "
            f"do not match the image size (expected cx in [0, {width - 1}], cy in [0, {height - 1}])"
        )
    return CameraIntrinsics(int(width), int(height), float(fx), float(fy), float(cx), float(cy))
