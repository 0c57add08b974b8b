"""On-disk cache of imported object models under ``HOME/cache/objects/<id>/``.

The key hashes the pipeline version, the scale and the bytes of the source file and, for a URDF,
of every mesh file it references, so a changed source or scale misses the cache. One ``.npz``
(vertices (n, 3) float64 metres, faces (m, 3) int32) and one ``.json`` (mass properties,
watertight, import report) per key; files are written atomically and older keys of the same id
are removed.
"""

from __future__ import annotations

import hashlib
import json
import re
from pathlib import Path

import numpy as np
import trimesh

from shared import home as home_mod
from shared.fileio import atomic_path, atomic_write_text
from shared.objects.mesh_import import PIPELINE_VERSION
from shared.objects.model import MassProperties, ObjectModel


def source_files(path: Path) -> list[Path]:
    """The files an import of ``path`` reads: the file itself and, for a URDF, its meshes."""
    path = Path(path)
    files = [path]
    if path.suffix.lower() == ".urdf":
        from shared.objects.urdf import read_urdf_geometry

        files += sorted({g.path for g in read_urdf_geometry(path) if g.path is not None})
    return files


def cache_key(path: Path, scale: float) -> str:
    """Hex digest identifying an import of ``path`` at ``scale`` (content based)."""
    digest = hashlib.sha256(f"v{PIPELINE_VERSION}|scale={float(scale)!r}".encode())
    for file in source_files(path):
        digest.update(b"|" + file.name.encode() + b"|")
        digest.update(file.read_bytes())
    return digest.hexdigest()[:24]


def _safe(object_id: str) -> str:
    return re.sub(r"[^A-Za-z0-9_.+-]", "_", object_id)


def cache_dir(object_id: str, home: Path | None = None) -> Path:
    root = Path(home) if home is not None else home_mod.home()
    path = root / "cache" / "objects" / _safe(object_id)
    path.mkdir(parents=True, exist_ok=True)
    return path


def read_cached(object_id: str, key: str, home: Path | None = None) -> dict | None:
    """The cached mesh and metadata for ``(object_id, key)``, or None on a miss or a damaged entry."""
    folder = cache_dir(object_id, home)
    npz, meta = folder / f"{key}.npz", folder / f"{key}.json"
    if not (npz.is_file() and meta.is_file()):
        return None
    try:
        with np.load(npz) as data:
            vertices, faces = data["vertices"], data["faces"]
        info = json.loads(meta.read_text())
        mass = MassProperties.from_dict(info["mass"])
    except (OSError, ValueError, KeyError):
        return None
    mesh = trimesh.Trimesh(vertices=vertices, faces=faces, process=False)
    return {"mesh": mesh, "mass": mass, "watertight": bool(info["watertight"]), "report": info["report"]}


def write_cached(model: ObjectModel, key: str, home: Path | None = None) -> None:
    """Store ``model``'s derived data under ``(model.id, key)`` atomically; drop older keys."""
    folder = cache_dir(model.id, home)
    with atomic_path(folder / f"{key}.npz") as tmp, open(tmp, "wb") as handle:
        np.savez(
            handle,
            vertices=np.asarray(model.mesh.vertices, dtype=np.float64),
            faces=np.asarray(model.mesh.faces, dtype=np.int32),
        )
    info = {"mass": model.mass.to_dict(), "watertight": model.watertight, "report": model.report}
    atomic_write_text(folder / f"{key}.json", json.dumps(info))
    for old in folder.iterdir():
        if old.stem != key and not old.name.startswith("."):
            old.unlink(missing_ok=True)
