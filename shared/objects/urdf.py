"""Read the geometry of a single-body URDF (the object, not a robot).

The collision geometry is preferred, the visual geometry is the fallback:
collision meshes, then visual meshes, then collision primitives, then visual
primitives (box, sphere, cylinder). Each element's ``<origin xyz rpy>`` (URDF
fixed-axis X-Y-Z, see :mod:`shared.geometry.pose`) and mesh ``scale`` (one or
three factors) are applied, so the result is in the URDF link frame, in the
file's units (metres by URDF convention).
"""

from __future__ import annotations

import xml.etree.ElementTree as ET
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from shared.errors import MeshError
from shared.geometry.pose import pos_rpy_to_pose


@dataclass(frozen=True)
class UrdfGeometry:
    """One ``<geometry>`` element of a link.

    kind : "mesh" | "box" | "sphere" | "cylinder"
    T_link_geom : (4, 4) float, metres, the element's ``<origin>``
    path : mesh file (kind "mesh"), resolved against the URDF folder
    scale : (3,) float, per-axis mesh scale (kind "mesh")
    size : (3,) float, metres (box); radius / length in metres (sphere, cylinder)
    role : "collision" | "visual"
    """

    kind: str
    T_link_geom: np.ndarray
    role: str
    path: Path | None = None
    scale: np.ndarray | None = None
    size: np.ndarray | None = None
    radius: float = 0.0
    length: float = 0.0


def _floats(text: str | None, n: int, default: float, what: str, urdf: Path) -> np.ndarray:
    if text is None or not text.strip():
        return np.full(n, default, dtype=float)
    try:
        values = np.array([float(v) for v in text.split()], dtype=float)
    except ValueError:
        raise MeshError(f"{urdf.name}: cannot parse {what} {text!r} as numbers") from None
    if n == 3 and values.size == 1:
        values = np.repeat(values, 3)
    if values.size != n or not np.all(np.isfinite(values)):
        raise MeshError(f"{urdf.name}: {what} {text!r} must have {n} finite numbers")
    return values


def _resolve(filename: str, urdf: Path) -> Path:
    """Resolve a URDF mesh filename: relative to the URDF, ``file://`` or ``package://pkg/rel``."""
    name = filename.strip()
    if name.startswith("file://"):
        name = name[len("file://"):]
    candidates = []
    if name.startswith("package://"):
        rel = name[len("package://"):]
        rel_no_pkg = rel.split("/", 1)[1] if "/" in rel else rel
        # look in the URDF folder and its parents (the package root)
        for base in [urdf.parent, *urdf.parent.parents][:4]:
            candidates += [base / rel_no_pkg, base / rel]
    else:
        candidates.append(Path(name) if Path(name).is_absolute() else urdf.parent / name)
    for cand in candidates:
        if cand.is_file():
            return cand
    raise MeshError(f"{urdf.name}: mesh file {filename!r} not found (looked next to the URDF)")


def _parse_element(elem: ET.Element, role: str, urdf: Path) -> UrdfGeometry | None:
    origin = elem.find("origin")
    xyz = _floats(origin.get("xyz") if origin is not None else None, 3, 0.0, "origin xyz", urdf)
    rpy = _floats(origin.get("rpy") if origin is not None else None, 3, 0.0, "origin rpy", urdf)
    T = pos_rpy_to_pose(np.concatenate([xyz, rpy]))
    geometry = elem.find("geometry")
    if geometry is None or len(geometry) == 0:
        return None
    shape = geometry[0]
    tag = shape.tag
    if tag == "mesh":
        filename = shape.get("filename")
        if not filename:
            raise MeshError(f"{urdf.name}: <mesh> without a filename")
        scale = _floats(shape.get("scale"), 3, 1.0, "mesh scale", urdf)
        return UrdfGeometry("mesh", T, role, path=_resolve(filename, urdf), scale=scale)
    if tag == "box":
        size = _floats(shape.get("size"), 3, np.nan, "box size", urdf)
        return UrdfGeometry("box", T, role, size=size)
    if tag == "sphere":
        radius = _floats(shape.get("radius"), 1, np.nan, "sphere radius", urdf)[0]
        return UrdfGeometry("sphere", T, role, radius=float(radius))
    if tag == "cylinder":
        radius = _floats(shape.get("radius"), 1, np.nan, "cylinder radius", urdf)[0]
        length = _floats(shape.get("length"), 1, np.nan, "cylinder length", urdf)[0]
        return UrdfGeometry("cylinder", T, role, radius=float(radius), length=float(length))
    raise MeshError(f"{urdf.name}: unsupported geometry <{tag}>")


def read_urdf_geometry(urdf: Path) -> list[UrdfGeometry]:
    """The geometry elements that define the object of ``urdf`` (see module docstring).

    Raises MeshError for unreadable XML, a URDF without geometry, or an
    articulated URDF (geometry on more than one link).
    """
    urdf = Path(urdf)
    try:
        root = ET.parse(urdf).getroot()
    except ET.ParseError as exc:
        raise MeshError(f"{urdf.name} is not valid URDF/XML: {exc}") from None
    if root.tag != "robot":
        raise MeshError(f"{urdf.name} is not a URDF (root element <{root.tag}>, expected <robot>)")
    links = []
    for link in root.findall("link"):
        collision = [g for e in link.findall("collision") if (g := _parse_element(e, "collision", urdf))]
        visual = [g for e in link.findall("visual") if (g := _parse_element(e, "visual", urdf))]
        if collision or visual:
            links.append((link.get("name", "?"), collision, visual))
    if not links:
        raise MeshError(f"{urdf.name} has no <collision> or <visual> geometry")
    if len(links) > 1:
        names = ", ".join(name for name, _, _ in links)
        raise MeshError(
            f"{urdf.name} is articulated (geometry on links {names}); "
            "only single-body objects can be imported"
        )
    _, collision, visual = links[0]
    for group in (
        [g for g in collision if g.kind == "mesh"] and collision,
        [g for g in visual if g.kind == "mesh"] and visual,
        collision,
        visual,
    ):
        if group:
            return list(group)
    raise MeshError(f"{urdf.name} has no usable geometry")  # pragma: no cover - links non-empty
