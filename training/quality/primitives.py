"""Generated training objects that fit a parallel gripper: boxes, cylinders, capsules and ellipsoids.

The built-in ``random_urdfs`` are blobby; household objects are mostly boxes, cans, bottles and balls.
:func:`primitive_meshes` draws such shapes with their smallest width within the jaws' opening, and
:func:`add_primitives` writes them as STL files and adds them to the catalogue in the ``train`` split (so
they can never be mistaken for evaluation objects). Sizes are metres; everything is drawn from ``rng``.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

KINDS = ("box", "cylinder", "capsule", "ellipsoid")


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
    else:
        raise ValueError(f"unknown primitive kind {kind!r}; choose from {', '.join(KINDS)}")
    return mesh


def add_primitives(count: int, folder: Path, rng: np.random.Generator, prefix: str = "prim") -> list[str]:
    """Write ``count`` primitives (kinds in turn) to ``folder`` and add them to the catalogue as ``train``
    objects named ``{prefix}-{kind}-{i:04d}``; returns their catalogue ids (existing names are reused)."""
    from shared.errors import InvalidInput
    from shared.objects.catalogue import Catalogue

    catalogue = Catalogue()
    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    ids = []
    for i in range(count):
        kind = KINDS[i % len(KINDS)]
        mesh = primitive_mesh(kind, rng)
        name = f"{prefix}-{kind}-{i:04d}"
        path = folder / f"{name}.stl"
        mesh.export(path)
        try:
            ids.append(catalogue.add(path, name=name, split="train").id)
        except InvalidInput:
            ids.append(catalogue.get(name).id)
    return ids
