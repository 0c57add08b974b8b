"""Size caps of mesh import, checked before any parsing: file size, then the face count from the file itself.

A mesh above :class:`MeshLimits` is refused with a :class:`MeshError` in well under a second, whatever its
size on disk: the byte size comes from ``stat``; the face count from the PLY header, the binary STL header
(or a streamed count of ``endfacet`` in ASCII STL) or a streamed count of ``f`` lines in OBJ (the file is then
already known to be under the byte cap). Without the caps, a 1 GiB sparse PLY took 45 s and 11 GB of memory
before it was refused.

Settings: ``DEPTHGRASP_MESH_MAX_BYTES`` (default 128 MiB) and ``DEPTHGRASP_MESH_MAX_FACES`` (default
1,000,000 triangles; the YCB scans have 16,384, a raw 3-D scan a few hundred thousand).
"""

from __future__ import annotations

import re
import struct
from pathlib import Path

from pydantic import Field
from pydantic_settings import BaseSettings, SettingsConfigDict

from shared.errors import MeshError

_CHUNK = 1 << 22  # bytes read at a time while counting
_PLY_HEADER_MAX = 1 << 16  # bytes: a PLY header is a few hundred
_PLY_ELEMENT = re.compile(rb"^element\s+(\w+)\s+(\d+)\s*$")


class MeshLimits(BaseSettings):
    """Caps of one mesh import (env prefix ``DEPTHGRASP_MESH_``)."""

    model_config = SettingsConfigDict(env_prefix="DEPTHGRASP_MESH_", frozen=True)

    max_bytes: int = Field(128 * 1024 * 1024, gt=0, description="largest mesh file, bytes")
    max_faces: int = Field(1_000_000, gt=0, description="most faces (triangles) in one mesh file")


def check_file_size(path: Path, limits: MeshLimits | None = None) -> int:
    """The size of ``path`` in bytes; :class:`MeshError` above ``limits.max_bytes`` (nothing is read)."""
    limits = limits or MeshLimits()
    size = Path(path).stat().st_size
    if size > limits.max_bytes:
        raise MeshError(f"{Path(path).name} is {_mib(size)}, more than the mesh import limit of "
                        f"{_mib(limits.max_bytes)} (DEPTHGRASP_MESH_MAX_BYTES); simplify the mesh first")
    return size


def check_mesh_file(path: Path, limits: MeshLimits | None = None) -> int | None:
    """Check the byte size and the face count of an OBJ / STL / PLY file before it is parsed.

    Returns the face count read from the file (None when the format does not say); :class:`MeshError`
    above the limits, or for a PLY that declares no face at all.
    """
    limits = limits or MeshLimits()
    path = Path(path)
    size = check_file_size(path, limits)
    suffix = path.suffix.lower()
    if suffix == ".ply":
        faces = _ply_faces(path)
    elif suffix == ".stl":
        faces = _stl_faces(path, size, limits.max_faces)
    elif suffix == ".obj":
        faces = _obj_faces(path, limits.max_faces)
    else:
        return None
    if faces is not None and faces > limits.max_faces:
        raise MeshError(f"{path.name} has at least {faces:,} faces, more than the mesh import limit of "
                        f"{limits.max_faces:,} (DEPTHGRASP_MESH_MAX_FACES); simplify the mesh first")
    if faces == 0 and suffix == ".ply":
        raise MeshError(f"{path.name} is not a valid PLY mesh: its header declares no face")
    return faces


def _mib(n: int) -> str:
    return f"{n / (1024 * 1024):,.1f} MiB"


def _ply_faces(path: Path) -> int | None:
    """Face count declared by a PLY header (None when the header is unreadable: the parser reports it)."""
    with open(path, "rb") as fh:
        head = fh.read(_PLY_HEADER_MAX)
    end = head.find(b"end_header")
    if not head.startswith(b"ply") or end < 0:
        return None
    faces = 0
    for line in head[:end].splitlines():
        m = _PLY_ELEMENT.match(line.strip())
        if m and m.group(1) == b"face":
            faces += int(m.group(2))
    return faces


def _stl_faces(path: Path, size: int, stop: int) -> int:
    """Triangles of an STL: the binary header's count when the size matches it, else ``endfacet`` count."""
    with open(path, "rb") as fh:
        head = fh.read(84)
    if len(head) == 84:
        (count,) = struct.unpack("<I", head[80:84])
        if size == 84 + 50 * count:
            return count
    return _count(path, (b"endfacet",), stop)


def _obj_faces(path: Path, stop: int) -> int:
    """Face lines (``f ...``) of an OBJ file (a polygon line counts once); stops counting above ``stop``."""
    with open(path, "rb") as fh:
        first = fh.read(2)
    return _count(path, (b"\nf ", b"\nf\t"), stop) + (first in (b"f ", b"f\t"))


def _count(path: Path, needles: tuple[bytes, ...], stop: int) -> int:
    """Occurrences of ``needles`` in the file, streamed in chunks (no match is split between two); returns
    early, with a partial count above ``stop``, once the count exceeds ``stop``."""
    keep = max(len(n) for n in needles) - 1
    count, tail = 0, b""
    with open(path, "rb") as fh:
        while chunk := fh.read(_CHUNK):
            buf = tail + chunk
            count += sum(buf.count(n) for n in needles)
            tail = buf[-keep:]
            count -= sum(tail.count(n) for n in needles)  # counted again with the next chunk
            if count > stop:
                return count
    return count + sum(tail.count(n) for n in needles)
