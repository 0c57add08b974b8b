"""Import a mesh file (OBJ, STL, PLY or a single-body URDF) as a cleaned :class:`ObjectModel`.

Pipeline (each step recorded in ``ObjectModel.report``):

1. read the triangles (URDF: collision geometry preferred, see :mod:`shared.objects.urdf`),
   apply the URDF origin and scale, then the user ``scale``; textures and normals are dropped;
   before any parsing, the file size and face count are checked against the caps of
   :mod:`shared.objects.mesh_limits` (``DEPTHGRASP_MESH_MAX_BYTES`` / ``_MAX_FACES``);
2. units check: the largest extent must lie in [5 mm, 2 m], otherwise MeshError suggesting ``--scale``;
3. merge duplicate vertices, drop degenerate and duplicate faces and unreferenced vertices
   (a body that is already closed by its own vertex indices is kept as it is: welding or
   dropping a zero-area sliver could only break it);
4. split into connected bodies, fill holes where trimesh can, fix winding and outward normals;
5. drop tiny disconnected fragments: bodies smaller than ``FRAGMENT_EXTENT_FRACTION`` of the
   object's size, and open bodies with less than ``FRAGMENT_AREA_FRACTION`` of its surface area;
6. union the closed bodies (manifold3d) so volume and inside tests are right (the
   ``random_urdfs`` objects and V-HACD meshes are made of several overlapping convex bodies);
7. watertightness; a surface that encloses no volume (flat, a single sheet) is rejected;
8. mass properties (unit density) and, lazily, the fcl BVH.

A mesh that stays open after repair is accepted with ``watertight=False`` and mass properties
of its convex hull (``report["mass_from"] == "convex_hull"``).
"""

from __future__ import annotations

import time
from pathlib import Path
from typing import Any, cast

import numpy as np
import trimesh

from shared.errors import MeshError
from shared.objects.entry import MESH_SUFFIXES, SUPPORTED_SUFFIXES
from shared.objects.mesh_limits import check_file_size, check_mesh_file
from shared.objects.model import MassProperties, ObjectModel, mass_properties
from shared.objects.urdf import UrdfGeometry, read_urdf_geometry

MIN_EXTENT = 0.005  # metres; smaller largest-extent -> probably not metres
MAX_EXTENT = 2.0  # metres; larger -> probably millimetres or centimetres
FRAGMENT_AREA_FRACTION = 0.002  # an open body with less of the total surface area is debris
FRAGMENT_EXTENT_FRACTION = 0.01  # a body smaller than this fraction of the object's size is debris
_UNIT_TOL = 1e-6  # float32 coordinates of a file: a 2 m box may read as 2.0000000298 m
MIN_VOLUME = 1e-9  # m^3 (1 mm^3): less is "no volume"
PIPELINE_VERSION = 3  # bump when the cleaning changes: invalidates caches


def import_mesh(
    path: str | Path,
    scale: float = 1.0,
    name: str | None = None,
    *,
    id: str | None = None,
    source: str = "user",
    split: str = "user",
) -> ObjectModel:
    """Read and clean the mesh at ``path``; returns an :class:`ObjectModel` in metres.

    ``scale`` (float > 0) multiplies the coordinates after the URDF's own scale;
    ``name`` defaults to the file stem, ``id`` to the name. Raises
    :class:`shared.errors.MeshError` with a clear message for a missing, empty or
    unreadable file, an unsupported format, wrong units or a surface without volume.
    """
    path = Path(path)
    t0 = time.perf_counter()
    vertices, faces, read_info = read_triangles(path, scale)
    name = name or path.stem
    mesh, report = clean_mesh(vertices, faces, label=path.name)
    report.update(read_info)
    mass, watertight = _mass(mesh, report, path.name)
    report["import_ms"] = round(1000.0 * (time.perf_counter() - t0), 2)
    return ObjectModel(
        id=id or name,
        name=name,
        source=source,
        split=split,
        mesh=mesh,
        mass=mass,
        watertight=watertight,
        report=report,
    )


# ----------------------------------------------------------------------------- reading


def read_triangles(path: Path, scale: float = 1.0) -> tuple[np.ndarray, np.ndarray, dict[str, Any]]:
    """Raw triangles of ``path``: vertices (n, 3) float metres (scale applied), faces (m, 3) int.

    Checks the file, the format, finiteness and the units (see module docstring).
    """
    path = Path(path)
    try:
        scale = float(scale)
    except (TypeError, ValueError):
        raise MeshError(f"scale must be a positive number, got {scale!r}") from None
    if not np.isfinite(scale) or scale <= 0:
        raise MeshError(f"scale must be a positive number, got {scale!r}")
    if not path.exists():
        raise MeshError(f"mesh file {path} does not exist")
    if not path.is_file():
        raise MeshError(f"{path} is not a file")
    if path.stat().st_size == 0:
        raise MeshError(f"mesh file {path.name} is empty (0 bytes)")
    suffix = path.suffix.lower()
    if suffix not in SUPPORTED_SUFFIXES:
        raise MeshError(
            f"{path.name}: unsupported format {suffix or '(no suffix)'!r}; use one of "
            + ", ".join(s.lstrip(".").upper() for s in SUPPORTED_SUFFIXES)
        )
    info: dict[str, Any] = {"format": suffix.lstrip("."), "scale": float(scale)}
    check_file_size(path)  # caps before any parsing (shared.objects.mesh_limits)
    if suffix == ".urdf":
        geometry = read_urdf_geometry(path)
        parts = [_urdf_part(g) for g in geometry]
        info["urdf_geometry"] = sorted({g.role + ":" + g.kind for g in geometry})
        offsets = np.cumsum([0] + [len(v) for v, _ in parts])[:-1]
        vertices = np.concatenate([v for v, _ in parts])
        faces = np.concatenate([f + o for (_, f), o in zip(parts, offsets, strict=True)])
    else:
        vertices, faces = _load_mesh_file(path)
    vertices = vertices * float(scale)
    info["faces_read"] = int(len(faces))
    finite = np.all(np.isfinite(vertices), axis=1)
    if not finite.all():
        good = finite[faces].all(axis=1)
        if not good.any():
            raise MeshError(f"{path.name}: every vertex has non-finite (NaN or infinite) coordinates")
        info["nonfinite_faces_removed"] = int((~good).sum())
        faces = faces[good]
    check_units(vertices[np.unique(faces)], path.name, scale)
    return vertices, faces, info


def _load_mesh_file(path: Path) -> tuple[np.ndarray, np.ndarray]:
    """Triangles of one OBJ/STL/PLY file in its own units (no processing); size caps checked first."""
    check_mesh_file(path)
    suffix = path.suffix.lower().lstrip(".")
    try:
        loaded: Any = trimesh.load(str(path), file_type=suffix, force="mesh", process=False,
                                   skip_materials=True)
    except Exception as exc:  # trimesh raises many types on garbage input
        raise MeshError(f"cannot read {path.name} as {suffix.upper()}: {exc or type(exc).__name__}") from None
    if isinstance(loaded, trimesh.Scene):  # force="mesh" gives an empty Scene for no geometry
        geoms = [g for g in loaded.geometry.values() if isinstance(g, trimesh.Trimesh)]
        loaded = trimesh.util.concatenate(geoms) if geoms else None
    faces = getattr(loaded, "faces", None)
    if loaded is None or faces is None or len(faces) == 0:
        raise MeshError(f"{path.name} is not a valid {suffix.upper()} mesh: no triangles found")
    vertices = np.asarray(loaded.vertices, dtype=float)
    faces = np.asarray(faces, dtype=np.int64)
    if faces.ndim != 2 or faces.shape[1] != 3 or faces.min() < 0 or faces.max() >= len(vertices):
        raise MeshError(f"{path.name} has invalid face indices")
    return vertices, faces


def _urdf_part(geom: UrdfGeometry) -> tuple[np.ndarray, np.ndarray]:
    """Vertices (n, 3) in the URDF link frame and faces (m, 3) of one URDF geometry element."""
    if geom.kind == "mesh":
        path = cast(Path, geom.path)  # read_urdf_geometry gives every mesh element its file
        if path.suffix.lower() not in MESH_SUFFIXES:
            raise MeshError(f"URDF mesh {path.name}: unsupported format (use OBJ, STL or PLY)")
        if path.stat().st_size == 0:
            raise MeshError(f"URDF mesh {path.name} is empty (0 bytes)")
        vertices, faces = _load_mesh_file(path)
        vertices = vertices * geom.scale
    else:
        dims: Any = {"box": geom.size, "sphere": [geom.radius],
                     "cylinder": [geom.radius, geom.length]}[geom.kind]
        if not np.all(np.isfinite(dims)) or np.any(np.asarray(dims) <= 0):
            raise MeshError(f"URDF <{geom.kind}> needs positive dimensions, got {list(dims)}")
        if geom.kind == "box":
            prim = trimesh.creation.box(extents=geom.size)
        elif geom.kind == "sphere":
            prim = trimesh.creation.icosphere(subdivisions=3, radius=geom.radius)
        else:
            prim = trimesh.creation.cylinder(radius=geom.radius, height=geom.length, sections=48)
        vertices, faces = np.asarray(prim.vertices), np.asarray(prim.faces)
    vertices = vertices @ geom.T_link_geom[:3, :3].T + geom.T_link_geom[:3, 3]
    return vertices, faces


def check_units(vertices: np.ndarray, label: str, scale: float = 1.0) -> None:
    """MeshError unless the largest extent of ``vertices`` (n, 3) metres is within [5 mm, 2 m]."""
    extent = float(np.ptp(vertices, axis=0).max()) if len(vertices) else 0.0
    if MIN_EXTENT * (1 - _UNIT_TOL) <= extent <= MAX_EXTENT * (1 + _UNIT_TOL):
        return
    if extent <= 0:
        raise MeshError(f"{label}: all vertices coincide, the mesh has no size")
    if extent > MAX_EXTENT:
        guesses = [(0.001, " - the file is probably in millimetres"), (0.01, " - probably centimetres")]
        problem = f"is {extent:.4g} m across (more than {MAX_EXTENT:g} m)"
    else:
        guesses = [(10.0, ""), (100.0, ""), (1000.0, "")]
        problem = f"is only {extent * 1000:.3g} mm across (less than {MIN_EXTENT * 1000:g} mm)"
    fits = [(f, why) for f, why in guesses if 0.02 <= extent * f <= 0.5]
    suggestion, hint = fits[0] if fits else (0.1 / extent, "")
    raise MeshError(
        f"{label} {problem} at scale {scale:g}{hint}; meshes must be in metres: "
        f"re-import with --scale {scale * suggestion:.4g}"
    )


def write_ply(mesh: trimesh.Trimesh, path: str | Path) -> None:
    """Write ``mesh`` as binary PLY with float64 vertices (trimesh's exporter writes float32).

    Exact coordinates keep a re-import of a cleaned mesh identical in topology and volume.
    """
    vertices = np.ascontiguousarray(mesh.vertices, dtype="<f8")
    faces = np.asarray(mesh.faces)
    header = (
        "ply\nformat binary_little_endian 1.0\ncomment depthgrasp cleaned mesh, metres\n"
        f"element vertex {len(vertices)}\nproperty double x\nproperty double y\nproperty double z\n"
        f"element face {len(faces)}\nproperty list uchar int vertex_indices\nend_header\n"
    )
    records = np.zeros(len(faces), dtype=[("n", "u1"), ("index", "<i4", (3,))])
    records["n"] = 3
    records["index"] = faces
    with open(path, "wb") as handle:
        handle.write(header.encode("ascii"))
        handle.write(vertices.tobytes())
        handle.write(records.tobytes())


# ----------------------------------------------------------------------------- cleaning


def clean_mesh(vertices: np.ndarray, faces: np.ndarray, label: str = "mesh") -> tuple[trimesh.Trimesh, dict]:
    """Steps 3-6 of the pipeline on raw triangles (metres); returns the mesh and a report dict.

    Bodies are first taken as the connected components of the *raw* face indices and cleaned one
    by one, so closed bodies that touch or overlap (V-HACD pieces sharing coincident vertices) are
    not welded into non-manifold edges; the faces of bodies that are still open after that (an STL
    triangle soup, texture seams) are pooled, cleaned together and split again.
    """
    counts = {"vertices_merged": 0, "degenerate_faces_removed": 0, "duplicate_faces_removed": 0}
    bodies = _clean_bodies(np.asarray(vertices, dtype=float), np.asarray(faces, dtype=np.int64), counts)
    if not bodies:
        raise MeshError(f"{label}: every face is degenerate, no surface left")
    report: dict[str, Any] = dict(counts)
    report["bodies"] = len(bodies)
    report["bodies_with_holes_filled"] = _fill_holes(bodies)
    bodies, report["cavities"] = _orient_bodies(bodies)
    closed, open_, fragments = _drop_debris(bodies)
    if not closed and not open_:
        raise MeshError(f"{label}: nothing but tiny fragments")
    report["bodies_unioned"] = 0
    if len(closed) > 1:
        report["bodies_unioned"] = len(closed)
        closed = [_union(closed, label)]
    report["fragments_removed"] = int(fragments)
    parts = closed + open_
    mesh = parts[0] if len(parts) == 1 else cast(trimesh.Trimesh, trimesh.util.concatenate(parts))
    mesh.remove_unreferenced_vertices()
    report["faces"] = int(len(mesh.faces))
    report["vertices"] = int(len(mesh.vertices))
    return mesh, report


def _clean_bodies(vertices: np.ndarray, faces: np.ndarray, counts: dict[str, int]) -> list[trimesh.Trimesh]:
    """The bodies of raw triangles: each raw component cleaned on its own, the open ones pooled,
    cleaned together and split again (``counts`` gathers what the cleaning removed)."""
    bodies: list[trimesh.Trimesh] = []
    pool: list[np.ndarray] = []  # faces of raw components that are not closed on their own
    for group in _raw_components(vertices, faces):
        if len(group) < 4:  # fewer than 4 triangles cannot close a volume (STL soups: 1 each)
            pool.append(faces[group])
            continue
        body = _submesh(vertices, faces[group])
        if body.is_watertight:
            # closed by its own indices (a union result, a V-HACD piece): welding coincident
            # vertices could only pinch it into non-manifold edges, and dropping a zero-area
            # sliver would open it, so it is kept as it is
            bodies.append(body)
            continue
        body = _clean_body(body, counts)
        if len(body.faces) == 0:
            continue
        if body.is_watertight:
            bodies.append(body)
        else:
            pool.append(faces[group])
    if pool:
        pooled = _clean_body(_submesh(vertices, np.concatenate(pool)), counts)
        if len(pooled.faces):
            bodies += split_bodies(pooled)
    return bodies


def _fill_holes(bodies: list[trimesh.Trimesh]) -> int:
    """Fill the holes of every open body in place; returns how many became closed."""
    holes_filled = 0
    for body in bodies:
        if not body.is_watertight:
            trimesh.repair.fill_holes(body)
            holes_filled += int(body.is_watertight)
    return holes_filled


def _drop_debris(bodies: list[trimesh.Trimesh]) -> tuple[list[trimesh.Trimesh], list[trimesh.Trimesh], int]:
    """The closed (solid) and open bodies that are not debris, and the number of debris bodies.

    Debris: an open body with a tiny share of the surface area, or any body whose size is a tiny
    fraction of the object's. Small closed bodies are otherwise kept: the random_urdfs and V-HACD
    objects are made of closed pieces that overlap, touch or float apart, all part of the object.
    """
    total_area = float(sum(b.area for b in bodies))
    size = float(np.ptp(np.vstack([b.bounds for b in bodies]), axis=0).max())

    def speck(body: trimesh.Trimesh) -> bool:
        return float(body.extents.max()) < FRAGMENT_EXTENT_FRACTION * size

    solid = [_is_solid(b) for b in bodies]
    closed = [b for b, ok in zip(bodies, solid, strict=True) if ok]
    open_ = [b for b, ok in zip(bodies, solid, strict=True) if not ok]
    n_before = len(closed) + len(open_)
    open_ = [b for b in open_ if b.area >= FRAGMENT_AREA_FRACTION * total_area and not speck(b)]
    closed = [b for b in closed if not speck(b)]
    return closed, open_, n_before - len(closed) - len(open_)


def _union(closed: list[trimesh.Trimesh], label: str) -> trimesh.Trimesh:
    """The boolean union (manifold3d) of overlapping closed bodies; MeshError when it fails or is empty."""
    try:
        union = trimesh.boolean.union(closed, engine="manifold")
    except Exception as exc:
        raise MeshError(f"{label}: the union of its {len(closed)} closed bodies failed: {exc}") from None
    if union is None or len(union.faces) == 0:
        raise MeshError(f"{label}: the union of its {len(closed)} closed bodies is empty")
    return union


def _orient_bodies(bodies: list[trimesh.Trimesh]) -> tuple[list[trimesh.Trimesh], int]:
    """Fix winding and outward normals, keeping cavities.

    A closed, consistently wound body with negative signed volume that lies inside a positive
    closed body is a cavity of it (the inner shells of a union result): it keeps its inward
    orientation and is joined to that body, so the pair is one solid. Every other body is made
    consistent and outward. Returns the bodies and the number of cavities.
    """
    positive, cavities, rest = [], [], []
    for body in bodies:
        consistent = body.is_watertight and body.is_winding_consistent
        if consistent and body.volume > 0:
            positive.append(body)
        elif consistent and body.volume < 0:
            cavities.append(body)
        else:
            rest.append(body)
    outer_of: dict[int, list[trimesh.Trimesh]] = {}
    for cavity in cavities:
        point = cavity.vertices[:1]
        owner = next((i for i, b in enumerate(positive) if b.contains(point)[0]), None)
        if owner is None:
            rest.append(cavity)  # an inside-out body on its own: flipped below
        else:
            outer_of.setdefault(owner, []).append(cavity)
    for body in rest:
        trimesh.repair.fix_normals(body)
    joined = [
        cast(trimesh.Trimesh, trimesh.util.concatenate([b, *outer_of[i]])) if i in outer_of else b
        for i, b in enumerate(positive)
    ]
    return joined + rest, sum(len(v) for v in outer_of.values())


def _is_solid(mesh: trimesh.Trimesh) -> bool:
    return bool(mesh.is_watertight and mesh.is_winding_consistent and mesh.volume > 0)


def _raw_components(vertices: np.ndarray, faces: np.ndarray) -> list[np.ndarray]:
    """Face index groups of the connected components of the raw index graph (no merging)."""
    from scipy.sparse import coo_matrix
    from scipy.sparse.csgraph import connected_components

    n = len(vertices)
    rows = faces[:, [0, 1, 2]].ravel()
    cols = faces[:, [1, 2, 0]].ravel()
    graph = coo_matrix((np.ones(len(rows), dtype=np.int8), (rows, cols)), shape=(n, n))
    count, labels = connected_components(graph, directed=False)
    if count == 1:
        return [np.arange(len(faces))]
    face_labels = labels[faces[:, 0]]
    order = np.argsort(face_labels, kind="stable")
    bounds = np.flatnonzero(np.diff(face_labels[order])) + 1
    return np.split(order, bounds)


def _submesh(vertices: np.ndarray, faces: np.ndarray) -> trimesh.Trimesh:
    used, inverse = np.unique(faces, return_inverse=True)
    return trimesh.Trimesh(vertices=vertices[used], faces=inverse.reshape(-1, 3), process=False)


def _clean_body(mesh: trimesh.Trimesh, counts: dict[str, int]) -> trimesh.Trimesh:
    """Merge duplicate vertices, drop degenerate / duplicate faces and unreferenced vertices
    (in place); ``counts`` accumulates what was removed."""
    n_vertices = len(mesh.vertices)
    mesh.merge_vertices(merge_tex=True, merge_norm=True)
    counts["vertices_merged"] += int(n_vertices - len(mesh.vertices))
    n_faces = len(mesh.faces)
    mesh.update_faces(mesh.nondegenerate_faces(height=1e-12))
    counts["degenerate_faces_removed"] += int(n_faces - len(mesh.faces))
    n_faces = len(mesh.faces)
    mesh.update_faces(_unique_oriented_faces(mesh.faces))
    counts["duplicate_faces_removed"] += int(n_faces - len(mesh.faces))
    mesh.remove_unreferenced_vertices()
    return mesh


def _mass(mesh: trimesh.Trimesh, report: dict, label: str) -> tuple[MassProperties, bool]:
    """Mass properties and watertightness of the cleaned ``mesh``; MeshError where there is no volume."""
    watertight = bool(_is_solid(mesh) and mesh.volume > MIN_VOLUME)
    report["watertight"] = watertight
    if watertight:
        report["mass_from"] = "mesh"
        return mass_properties(mesh), True
    try:
        hull = mesh.convex_hull
        hull_volume = float(hull.volume)
    except Exception:
        hull_volume = 0.0
    if not hull_volume > MIN_VOLUME:
        raise MeshError(
            f"{label} encloses no volume (a flat or degenerate surface, convex hull {hull_volume:.3g} m^3); "
            "a graspable object must be a solid"
        )
    report["mass_from"] = "convex_hull"
    props = mass_properties(hull)
    max_radius = float(np.linalg.norm(mesh.vertices - props.center_of_mass, axis=1).max())
    return (
        MassProperties(
            props.center_of_mass, props.principal_axes, props.principal_moments, props.volume, max_radius
        ),
        False,
    )


def _unique_oriented_faces(faces: np.ndarray) -> np.ndarray:
    """Mask (m,) keeping the first of faces that repeat with the *same* orientation.

    Two faces on the same three vertices with opposite winding are kept: they are the touching
    faces of two closed bodies (V-HACD pieces), each needed to close its body.
    """
    faces = np.asarray(faces)
    roll = np.argmin(faces, axis=1)
    idx = (roll[:, None] + np.arange(3)) % 3
    canonical = np.take_along_axis(faces, idx, axis=1)
    _, first = np.unique(canonical, axis=0, return_index=True)
    mask = np.zeros(len(faces), dtype=bool)
    mask[first] = True
    return mask


def split_bodies(mesh: trimesh.Trimesh) -> list[trimesh.Trimesh]:
    """Split ``mesh`` into bodies across *manifold* pairings of its edges.

    An edge shared by two faces joins them. An edge shared by 2k > 2 faces (closed bodies touching
    or overlapping along it, e.g. a V-HACD STL soup after vertex merging) joins each face running
    one way along the edge to one running the other way such that the two bound a solid wedge
    (their inner sides face each other, narrower than pi), preferring a face of the same
    manifold patch and then the nearest in face order: writers emit the triangles of a body
    together, and overlapping bodies make the angular rule alone ambiguous. Faces are not modified.
    """
    faces = np.asarray(mesh.faces, dtype=np.int64)
    m = len(faces)
    directed = np.stack([faces, np.roll(faces, -1, axis=1)], axis=-1).reshape(-1, 2)
    face_of = np.repeat(np.arange(m), 3)
    key = np.sort(directed, axis=1)
    _, inverse, counts = np.unique(key, axis=0, return_inverse=True, return_counts=True)
    inverse = inverse.reshape(-1)
    order = np.argsort(inverse, kind="stable")
    starts = np.concatenate([[0], np.cumsum(counts)[:-1]])
    two = counts == 2
    pairs = [np.stack([face_of[order[starts[two]]], face_of[order[starts[two] + 1]]], axis=1)]
    # patches joined by manifold edges alone: a face pairs with a face of its own patch first
    patch = _components(pairs[0], m)
    vertices = np.asarray(mesh.vertices, dtype=float)
    third = np.roll(faces, -2, axis=1).reshape(-1)  # the vertex opposite each directed edge
    for g in np.flatnonzero(counts > 2):
        members = order[starts[g]: starts[g] + counts[g]]
        lo, hi = key[members[0]]
        forward = directed[members, 0] == lo
        theta = _angles_around_edge(vertices[lo], vertices[hi], vertices[third[members]])
        ahead, back = face_of[members[forward]], face_of[members[~forward]]
        # a face running lo -> hi has its inside towards decreasing angle, one running back towards
        # increasing angle: a pair bounds a solid wedge of width (theta_ahead - theta_back) mod 2 pi,
        # which for convex pieces lies strictly between 0 and pi
        width = np.mod(theta[forward][:, None] - theta[~forward][None, :], 2 * np.pi)
        bad_wedge = (width < 1e-9) | (width > np.pi - 1e-9)
        other_patch = patch[ahead][:, None] != patch[back][None, :]
        gap = np.abs(ahead[:, None] - back[None, :]) + m * other_patch + 2 * m * bad_wedge
        used_a, used_b = set(), set()
        for flat in np.argsort(gap, axis=None, kind="stable"):
            i, j = divmod(int(flat), len(back))
            if i not in used_a and j not in used_b:
                used_a.add(i)
                used_b.add(j)
                pairs.append(np.array([[ahead[i], back[j]]]))
    labels = _components(np.concatenate(pairs), m)
    order = np.argsort(labels, kind="stable")
    bounds = np.flatnonzero(np.diff(labels[order])) + 1
    return [_submesh(vertices, faces[group]) for group in np.split(order, bounds)]


def _angles_around_edge(start: np.ndarray, end: np.ndarray, points: np.ndarray) -> np.ndarray:
    """Angle (k,) in [0, 2 pi) of ``points`` (k, 3) around the edge start -> end (right-handed)."""
    axis = (end - start) / np.linalg.norm(end - start)
    radial = points - start
    radial = radial - np.outer(radial @ axis, axis)
    x = radial[0] / np.linalg.norm(radial[0])
    y = np.cross(axis, x)
    return np.mod(np.arctan2(radial @ y, radial @ x), 2 * np.pi)


def _components(pairs: np.ndarray, n: int) -> np.ndarray:
    """Connected-component label (n,) of n nodes joined by index ``pairs`` (k, 2)."""
    from scipy.sparse import coo_matrix
    from scipy.sparse.csgraph import connected_components

    graph = coo_matrix((np.ones(len(pairs), dtype=np.int8), (pairs[:, 0], pairs[:, 1])), shape=(n, n))
    return connected_components(graph, directed=False)[1]
