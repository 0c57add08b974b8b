"""The catalogue entry: what identifies an object without loading its mesh."""

from __future__ import annotations

import re
from pathlib import Path

from pydantic import BaseModel, ConfigDict, Field

from shared.errors import InvalidInput

SOURCES = ("pybullet_data", "user", "folder")
MESH_SUFFIXES = (".obj", ".stl", ".ply")
SUPPORTED_SUFFIXES = MESH_SUFFIXES + (".urdf",)
_NAME_RE = re.compile(r"^[A-Za-z0-9][A-Za-z0-9_.+-]{0,127}$")


class ObjectEntry(BaseModel):
    """One object of the catalogue.

    id : stable identifier (``rnd-000`` ... ``rnd-999``, ``pb-duck``, ``usr-<name>``, ``<folder>-<stem>``)
    name : human name (unique in the catalogue)
    source : ``pybullet_data`` (built in), ``user`` (added with ``objects add``) or ``folder`` (ad hoc)
    split : ``train`` for built-ins, ``test`` for folder selections, user-defined for added objects
    path : the mesh or URDF file the model is imported from
    scale : uniform factor applied after the file's own (URDF) scale
    origin : for user objects, the file they were imported from (provenance only, never read again)
    """

    model_config = ConfigDict(frozen=True)

    id: str
    name: str
    source: str
    split: str
    path: Path
    scale: float = Field(default=1.0, gt=0)
    origin: str | None = None


def check_label(value: str, what: str) -> str:
    """Validate a user-chosen name or split label; returns it stripped. InvalidInput otherwise."""
    value = (value or "").strip()
    if not _NAME_RE.match(value):
        raise InvalidInput(
            f"invalid {what} {value!r}: use 1-128 letters, digits, '_', '-', '.', '+', "
            "starting with a letter or digit"
        )
    return value
