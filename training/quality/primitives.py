"""Generated objects: primitives that fit a parallel gripper, and shapes held by a part only.

The built-in ``random_urdfs`` are blobby; household objects are mostly boxes, cans, bottles and balls.
:func:`primitive_mesh` draws such shapes (``KINDS``) with their smallest width within the jaws' opening.
``PART_KINDS`` are shapes wider than the opening that a gripper holds by one part: open cups and bowls (by the
rim), mugs (rim or handle) and hammer-like tools (handle or head); they are validation shapes for grasps away
from the object's centre. ``THIN_KINDS`` are flat shapes (plates 4-20 mm thick, some with a hole, as scissors'
or a clamp's flat parts) and bent tubes (arcs, banana-like: their centroid lies off the object), validation
shapes for grasps of objects seen face-on. ``LARGE_KINDS`` are packaging-sized boxes ("slabs": 30-75 mm
thick, the other two sides 85-230 mm, so the jaws fit across the thickness only, like cereal, cracker or
sugar boxes), a validation shape for large flat faces. :func:`add_primitives` writes shapes as STL files and
adds them to the catalogue in the ``train`` split (so they can never be mistaken for evaluation objects).
Sizes are metres; everything is drawn from ``rng``.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

KINDS = ("box", "cylinder", "capsule", "ellipsoid")
PART_KINDS = ("cup", "bowl", "mug", "tool")
THIN_KINDS = ("plate", "arc")
LARGE_KINDS = ("slab",)
ALL_KINDS = KINDS + PART_KINDS + THIN_KINDS + LARGE_KINDS


def primitive_mesh(kind: str, rng: np.random.Generator):
    """One watertight ``trimesh.Trimesh`` of ``kind`` centred at the origin, randomly sized and turned."""
    import trimesh

    if kind == "box":
        a = rng.uniform(0.02, 0.07)
        b = rng.uniform(a, 0.11)
        mesh = trimesh.creation.box((a, b, rng.uniform(b, 0.2)))
    elif kind == "cylinder":
        mesh = trimesh.creation.cylinder(radius=rng.uniform(0.015, 0.037), height=rng.uniform(0.04, 0.2),
                                         sections=32)
    elif kind == "capsule":
        mesh = trimesh.creation.capsule(height=rng.uniform(0.03, 0.12), radius=rng.uniform(0.015, 0.035))
    elif kind == "ellipsoid":
        mesh = trimesh.creation.icosphere(subdivisions=3, radius=1.0)
        radii = np.sort(rng.uniform(0.015, 0.05, 3))
        radii[0] = min(radii[0], 0.037)
        mesh.apply_scale(radii)
    elif kind == "slab":
        b = rng.uniform(0.085, 0.17)
        mesh = trimesh.creation.box((rng.uniform(0.03, 0.075), b, rng.uniform(b, 0.23)))
    elif kind == "plate":
        mesh = _plate(rng)
    elif kind == "arc":
        mesh = _arc(rng)
        mesh.apply_translation(-mesh.bounds.mean(axis=0))
    elif kind in PART_KINDS:
        mesh = _part_mesh(kind, rng)
        mesh.apply_translation(-mesh.bounds.mean(axis=0))
    else:
        raise ValueError(f"unknown primitive kind {kind!r}; choose from {', '.join(ALL_KINDS)}")
    return mesh


def _part_mesh(kind: str, rng: np.random.Generator):
    """A cup, bowl, mug or tool (``PART_KINDS``), watertight, base or handle axis along z."""
    import trimesh

    if kind in ("cup", "mug"):
        radius = rng.uniform(0.042, 0.065) if kind == "cup" else rng.uniform(0.035, 0.048)
        cup = _vessel(radius, radius * rng.uniform(0.75, 1.0), rng.uniform(0.07, 0.13),
                      rng.uniform(0.003, 0.006))
        if kind == "cup":
            return cup
        return trimesh.boolean.union([cup, _handle(radius, cup.bounds[1, 2], rng)])
    if kind == "bowl":
        top = rng.uniform(0.06, 0.09)
        return _vessel(top, top * rng.uniform(0.35, 0.6), rng.uniform(0.045, 0.08), rng.uniform(0.003, 0.006),
                       curved=True)
    length, r = rng.uniform(0.12, 0.2), rng.uniform(0.01, 0.018)
    handle = trimesh.creation.cylinder(radius=r, height=length, sections=24)
    head = trimesh.creation.box((rng.uniform(0.09, 0.15), rng.uniform(0.025, 0.045),
                                 rng.uniform(0.025, 0.045)))
    head.apply_translation((0.0, 0.0, length / 2))
    return trimesh.boolean.union([handle, head])


def _plate(rng: np.random.Generator):
    """A flat plate 4-20 mm thick (z), 40-150 mm by 30-90 mm, with a round hole through it half the time."""
    import trimesh

    thickness, length = rng.uniform(0.004, 0.02), rng.uniform(0.04, 0.15)
    width = rng.uniform(0.03, min(0.09, length))
    plate = trimesh.creation.box((length, width, thickness))
    if rng.random() < 0.5:
        hole = trimesh.creation.cylinder(radius=rng.uniform(0.2, 0.35) * width, height=3 * thickness,
                                         sections=24)
        hole.apply_translation((rng.uniform(-0.25, 0.25) * length, 0.0, 0.0))
        plate = trimesh.boolean.difference([plate, hole])
    return plate


def _arc(rng: np.random.Generator):
    """A bent tube (a torus cut by a chord): 12-20 mm radius, bent on a 50-100 mm radius, 90-240 mm across."""
    import trimesh

    major, minor = rng.uniform(0.05, 0.1), rng.uniform(0.012, 0.02)
    ring = trimesh.creation.torus(major_radius=major, minor_radius=minor, major_sections=48,
                                  minor_sections=16)
    cut = major * rng.uniform(0.1, 0.45)  # keep the part beyond x = cut: a shorter or longer arc
    keep = trimesh.creation.box((2 * major, 4 * major, 4 * minor))
    keep.apply_translation((cut + major, 0.0, 0.0))
    return trimesh.boolean.intersection([ring, keep])


def _vessel(top: float, bottom: float, height: float, wall: float, curved: bool = False):
    """An open vessel revolved about z: outer radius ``bottom`` at z = 0 to ``top`` at ``height`` (straight,
    or along a quarter ellipse with ``curved``), walls and floor ``wall`` thick."""
    import trimesh

    k = np.linspace(0.0, 1.0, 12)
    if curved:
        r, z = bottom + (top - bottom) * np.sin(k * np.pi / 2), height * (1.0 - np.cos(k * np.pi / 2))
    else:
        r, z = bottom + (top - bottom) * k, height * k
    outer = np.column_stack([r, z])
    inner = np.column_stack([np.maximum(r - wall, wall), np.maximum(z, wall)])[::-1]
    profile = np.vstack([[0.0, 0.0], outer, inner, [0.0, wall]])
    return trimesh.creation.revolve(profile, sections=48)


def _handle(radius: float, height: float, rng: np.random.Generator):
    """A mug handle: the outer half of a torus in the x-z plane, on the side of a vessel of ``radius``."""
    import trimesh

    major, minor = rng.uniform(0.022, 0.032), rng.uniform(0.005, 0.008)
    ring = trimesh.creation.torus(major_radius=major, minor_radius=minor, major_sections=32,
                                  minor_sections=12)
    ring.apply_transform(trimesh.transformations.rotation_matrix(np.pi / 2, (1.0, 0.0, 0.0)))
    ring.apply_translation((radius - 0.004, 0.0, height / 2))
    keep = trimesh.creation.box((0.1, 0.1, 0.2))
    keep.apply_translation((radius - 0.006 + 0.05, 0.0, height / 2))
    return trimesh.boolean.intersection([ring, keep])


def add_primitives(count: int, folder: Path, rng: np.random.Generator, prefix: str = "prim",
                   kinds: tuple[str, ...] = KINDS) -> list[str]:
    """Write ``count`` shapes (``kinds`` in turn) to ``folder`` and add them to the catalogue as ``train``
    objects named ``{prefix}-{kind}-{i:04d}``; returns their catalogue ids (existing names are reused)."""
    from shared.errors import InvalidInput
    from shared.objects.catalogue import Catalogue

    catalogue = Catalogue()
    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    ids = []
    for i in range(count):
        kind = kinds[i % len(kinds)]
        mesh = primitive_mesh(kind, rng)
        name = f"{prefix}-{kind}-{i:04d}"
        path = folder / f"{name}.stl"
        mesh.export(path)
        try:
            ids.append(catalogue.add(path, name=name, split="train").id)
        except InvalidInput:
            ids.append(catalogue.get(name).id)
    return ids
