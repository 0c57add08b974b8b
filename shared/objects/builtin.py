"""Built-in training objects, read from the ``pybullet_data`` package (a dependency).

* ``rnd-000`` ... ``rnd-999``: the procedurally generated ``random_urdfs`` objects at the scale
  their URDFs give (largest extents 6-21 cm, median 12 cm), named ``random_000`` ...; the ones in
  ``BROKEN_RANDOM_URDFS`` (unreadable data or millimetre-thin wafers, nothing a hand can grasp
  or a depth camera see) are left out, so 995 of the 1,000 are listed.
* ``pb-*``: the named graspable meshes of ``pybullet_data``, each scaled to hand size (largest
  extent 6-15 cm for a parallel-jaw hand with an ~8 cm opening). The extents after scaling are
  given next to each entry.

All built-ins have source ``pybullet_data`` and split ``train``. The YCB scans
(``../shared/objects/ycb``) are the unseen evaluation set and are never built in.
Listing never loads a mesh.
"""

from __future__ import annotations

from functools import lru_cache
from pathlib import Path

from shared.objects.entry import ObjectEntry

NUM_RANDOM_URDFS = 1000
#: random_urdfs that cannot be imported, left out of the catalogue (their ids stay unused)
BROKEN_RANDOM_URDFS: dict[int, str] = {
    168: "every vertex of 168.obj is NaN",
    295: "a 1 mm thin wafer, 17 mm across",
    297: "a 1 mm thin wafer, 17 mm across",
    602: "a 2 mm thin wafer, 15 mm across",
    824: "a 0.1 mm thin wafer, 8 mm across",
}  # measured on pybullet_data 3.2.7; the other 995 have largest extents of 6-21 cm

# id, name, file relative to pybullet_data, scale            largest extents after scaling (m)
NAMED_OBJECTS: tuple[tuple[str, str, str, float], ...] = (
    ("pb-duck", "duck", "duck_vhacd.urdf", 1.2),  # 0.100 x 0.092 x 0.070
    ("pb-teddy", "teddy", "teddy_vhacd.urdf", 1.1),  # 0.084 x 0.102 x 0.069
    ("pb-mug", "mug", "objects/mug.urdf", 1.0),  # 0.082 x 0.122 x 0.100
    ("pb-soccerball", "soccerball", "soccerball.urdf", 0.07),  # 0.070 sphere
    ("pb-cube", "cube", "cube.urdf", 0.06),  # 0.060 cube
    ("pb-sphere", "sphere", "sphere_small.urdf", 1.0),  # 0.060 sphere
    ("pb-jenga", "jenga", "jenga/jenga.urdf", 1.0),  # 0.150 x 0.050 x 0.030
    ("pb-lego", "lego", "lego/lego_vhacd.obj", 0.2),  # 0.064 x 0.046 x 0.064
    ("pb-domino", "domino", "domino/domino.urdf", 2.0),  # 0.013 x 0.051 x 0.102
    ("pb-toy-cube", "toy_cube", "toys/cube.obj", 1.0),  # 0.087 x 0.087 x 0.065
    ("pb-toy-cylinder", "toy_cylinder", "toys/cylinder.obj", 1.0),  # 0.077 x 0.116 x 0.058
    ("pb-toy-prism", "toy_prism", "toys/prism.obj", 1.0),  # 0.084 x 0.064 x 0.118
    ("pb-shape-sorter", "shape_sorter", "toys/shape_sorter.obj", 0.3),  # 0.120 cube with holes
    ("pb-concave-box", "concave_box", "toys/concave_box.obj", 0.06),  # 0.120 x 0.120 x 0.012 tray
    ("pb-bunny", "bunny", "bunny.obj", 0.06),  # 0.056 x 0.087 x 0.119
    ("pb-stone", "stone", "stone.obj", 0.25),  # 0.124 x 0.124 x 0.043
    ("pb-torus", "torus", "torus/torus_textured.obj", 0.07),  # 0.105 x 0.035 x 0.105 ring
)


def pybullet_data_dir() -> Path:
    """The installed ``pybullet_data`` folder."""
    import pybullet_data

    return Path(pybullet_data.getDataPath())


def random_urdf_id(index: int) -> str:
    """Stable id of ``random_urdfs/NNN``: ``rnd-NNN``."""
    return f"rnd-{index:03d}"


@lru_cache(maxsize=1)
def builtin_entries() -> tuple[ObjectEntry, ...]:
    """All built-in entries, ``rnd-*`` first, then ``pb-*`` (no file is opened)."""
    root = pybullet_data_dir()
    entries = [
        ObjectEntry.model_construct(
            id=random_urdf_id(i),
            name=f"random_{i:03d}",
            source="pybullet_data",
            split="train",
            path=root / "random_urdfs" / f"{i:03d}" / f"{i:03d}.urdf",
            scale=1.0,
            origin=None,
        )
        for i in range(NUM_RANDOM_URDFS)
        if i not in BROKEN_RANDOM_URDFS
    ]
    entries += [
        ObjectEntry(id=oid, name=name, source="pybullet_data", split="train", path=root / rel, scale=scale)
        for oid, name, rel, scale in NAMED_OBJECTS
    ]
    return tuple(entries)
