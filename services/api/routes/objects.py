"""``/objects``: list the catalogue, import a mesh (the CLI's import checks; the upload cap applies).

Imported meshes go to this server's catalogue (``DEPTHGRASP_HOME``); workers on other machines see them when
they share that home (the compose file mounts one volume for all).
"""

from __future__ import annotations

import re
import tempfile
from pathlib import Path
from typing import Annotated

from fastapi import APIRouter, Depends, File, Form, Query, UploadFile

from services.api.auth import require_key, require_read_key
from services.api.schemas import ErrorPublic
from shared.errors import InvalidInput

router = APIRouter(prefix="/objects", tags=["objects"])
ERRORS = {401: {"model": ErrorPublic}, 413: {"model": ErrorPublic}, 422: {"model": ErrorPublic}}
MESH_SUFFIXES = (".obj", ".stl", ".ply")
NAME = r"^[A-Za-z0-9][A-Za-z0-9_.-]{0,63}$"


@router.get("", responses=ERRORS, dependencies=[Depends(require_read_key)], summary="Catalogue objects")
def list_objects(set_: str = Query("all", alias="set", max_length=512), offset: int = Query(0, ge=0),
                 limit: int = Query(100, ge=1, le=1000)) -> dict:
    from shared.objects.catalogue import Catalogue

    entries = Catalogue().select(set_)
    items = [{"id": e.id, "name": e.name, "source": e.source, "split": e.split, "scale": e.scale}
             for e in entries[offset:offset + limit]]
    return {"items": items, "total": len(entries), "offset": offset, "limit": limit}


@router.post("", status_code=201, responses=ERRORS, dependencies=[Depends(require_key)],
             summary="Import a mesh (OBJ, STL, PLY) into the catalogue")
def add_object(mesh: Annotated[UploadFile, File(description="OBJ, STL or PLY mesh")],
               name: Annotated[str | None, Form(pattern=NAME)] = None,
               scale: Annotated[float, Form(gt=0, le=1000)] = 1.0,
               split: Annotated[str, Form(pattern=NAME)] = "user") -> dict:
    from shared.objects.catalogue import Catalogue

    suffix = Path(mesh.filename or "").suffix.lower()
    if suffix not in MESH_SUFFIXES:
        raise InvalidInput(f"mesh: the file must end in {', '.join(MESH_SUFFIXES)}")
    stem = re.sub(r"[^A-Za-z0-9_.-]+", "_", Path(mesh.filename).stem)[:64] or "mesh"
    with tempfile.TemporaryDirectory(prefix="dg-upload-") as tmp:
        path = Path(tmp) / f"{stem}{suffix}"
        with open(path, "wb") as fh:
            while chunk := mesh.file.read(1 << 20):
                fh.write(chunk)
        catalogue = Catalogue()
        entry = catalogue.add(path, name=name or stem, scale=scale, split=split)
        summary = catalogue.load(entry).summary()
    return {"id": entry.id, "name": entry.name, "split": entry.split, "scale": entry.scale, **summary}
