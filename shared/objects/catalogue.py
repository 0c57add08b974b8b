"""The object catalogue: built-in training objects plus user-added ones, selection and cached loading.

State lives under the home folder (``DEPTHGRASP_HOME``)::

    HOME/catalogue/objects.json      user-added entries (written atomically, under a file lock)
    HOME/catalogue/meshes/ID.ply     their cleaned meshes (metres), so the catalogue never
                                     depends on the original file
    HOME/cache/objects/ID/KEY.*      derived data (cleaned mesh, mass properties), see cache.py

Selection specs (:meth:`Catalogue.select`), tried in this order:

* a folder of meshes (``../shared/objects/ycb``): every OBJ/STL/PLY/URDF in it, imported ad hoc
  with split ``test`` and source ``folder``, never added to the catalogue; a file
  ``X_collision*.ext`` next to ``X.*`` and meshes referenced by a URDF of the folder are skipped;
* a single mesh file, likewise ad hoc;
* a comma-separated list of specs (``rnd-001,duck,pb-*``);
* ``all``; an exact id or name; a split name (``train``, ``test``, user-defined);
* a glob over ids and names (``rnd-01*``, ``toy_*``).

Anything else raises NotFound naming the closest ids and names.
"""

from __future__ import annotations

import contextlib
import difflib
import fcntl
import fnmatch
import json
import re
from collections.abc import Iterator
from dataclasses import replace
from pathlib import Path
from typing import TYPE_CHECKING

from shared import home as home_mod
from shared.errors import InvalidInput, NotFound
from shared.fileio import atomic_path, atomic_write_text
from shared.objects.builtin import builtin_entries
from shared.objects.entry import SUPPORTED_SUFFIXES, ObjectEntry, check_label

if TYPE_CHECKING:  # trimesh (via model / cache / mesh_import) is imported only when a mesh is loaded
    from shared.objects.model import ObjectModel

__all__ = ["Catalogue", "ObjectEntry"]

_CATALOGUE_VERSION = 1


class Catalogue:
    """Catalogue rooted at ``home`` (default :func:`shared.home.home`)."""

    def __init__(self, home: Path | None = None):
        self.home = Path(home) if home is not None else home_mod.home()
        self.dir = self.home / "catalogue"
        self.file = self.dir / "objects.json"
        self.mesh_dir = self.dir / "meshes"

    # ------------------------------------------------------------------ listing
    def builtin(self) -> list[ObjectEntry]:
        return list(builtin_entries())

    def user_entries(self) -> list[ObjectEntry]:
        """Entries added with :meth:`add`, in the order they were added."""
        return [self._entry_from_record(r) for r in self._read_records()]

    def entries(self) -> list[ObjectEntry]:
        """Built-in entries followed by user-added ones (no mesh is loaded)."""
        return self.builtin() + self.user_entries()

    def splits(self) -> dict[str, int]:
        """Number of entries per split."""
        counts: dict[str, int] = {}
        for entry in self.entries():
            counts[entry.split] = counts.get(entry.split, 0) + 1
        return counts

    def get(self, id_or_name: str) -> ObjectEntry:
        """The entry with this id (or else name); NotFound with the closest matches."""
        entries = self.entries()
        for entry in entries:
            if entry.id == id_or_name:
                return entry
        for entry in entries:
            if entry.name == id_or_name:
                return entry
        raise NotFound(f"no object {id_or_name!r}{_closest(id_or_name, entries)}")

    def select(self, spec: str) -> list[ObjectEntry]:
        """Entries matching ``spec`` (see module docstring), in catalogue order, without duplicates."""
        spec = (spec or "").strip()
        if not spec:
            raise InvalidInput("empty object selection; give an id, name, glob, split, folder or a list")
        path = Path(spec).expanduser()
        try:
            is_dir, is_file = path.is_dir(), path.is_file()
        except OSError:  # e.g. a long comma list is no valid file name
            is_dir = is_file = False
        if is_dir:
            return folder_entries(path)
        if is_file and path.suffix.lower() in SUPPORTED_SUFFIXES:
            return [_adhoc_entry(path, path.parent)]
        if "," in spec:
            seen: dict[str, ObjectEntry] = {}
            for part in spec.split(","):
                if part.strip():
                    for entry in self.select(part):
                        seen.setdefault(entry.id, entry)
            if not seen:
                raise InvalidInput(f"empty object selection {spec!r}")
            return list(seen.values())
        entries = self.entries()
        if spec == "all":
            return entries
        exact = [e for e in entries if e.id == spec] or [e for e in entries if e.name == spec]
        if exact:
            return exact[:1]
        by_split = [e for e in entries if e.split == spec]
        if by_split:
            return by_split
        if any(ch in spec for ch in "*?["):
            matched = [e for e in entries if _glob(e.id, spec) or _glob(e.name, spec)]
            if matched:
                return matched
            raise NotFound(f"no object matches the pattern {spec!r}{_closest(spec, entries)}")
        splits = ", ".join(sorted({e.split for e in entries}))
        raise NotFound(
            f"no object, split or folder {spec!r}{_closest(spec, entries)} (splits: {splits})"
        )

    # ------------------------------------------------------------------ loading
    def load(self, obj: str | ObjectEntry) -> ObjectModel:
        """The cleaned :class:`ObjectModel` of an entry (or id / name); derived data cached on disk.

        ``model.report["cache"]`` says ``hit`` or ``miss``.
        """
        from shared.objects import cache
        from shared.objects.mesh_import import import_mesh
        from shared.objects.mesh_limits import check_file_size
        from shared.objects.model import ObjectModel

        entry = obj if isinstance(obj, ObjectEntry) else self.get(obj)
        if not entry.path.is_file():
            raise NotFound(f"object {entry.id}: its mesh file {entry.path} is missing")
        check_file_size(entry.path)  # the cache key reads the files whole: cap them first
        for file in cache.source_files(entry.path)[1:]:  # a URDF's meshes
            check_file_size(file)
        key = cache.cache_key(entry.path, entry.scale)
        cached = cache.read_cached(entry.id, key, self.home)
        if cached is not None:
            return ObjectModel(
                id=entry.id,
                name=entry.name,
                source=entry.source,
                split=entry.split,
                mesh=cached["mesh"],
                mass=cached["mass"],
                watertight=cached["watertight"],
                report={**cached["report"], "cache": "hit"},
            )
        model = import_mesh(
            entry.path, entry.scale, entry.name, id=entry.id, source=entry.source, split=entry.split
        )
        cache.write_cached(model, key, self.home)
        return replace(model, report={**model.report, "cache": "miss"})

    # ------------------------------------------------------------------ adding
    def add(
        self, path: str | Path, name: str | None = None, scale: float = 1.0, split: str = "user"
    ) -> ObjectEntry:
        """Import ``path`` and record it; nothing is written when the import fails.

        The cleaned mesh is copied to ``HOME/catalogue/meshes/<id>.ply``; ``name`` (default: the
        file stem) must be new; ``split`` is any label (``train``, ``test``, ``user``, ...).
        Raises MeshError for a bad mesh, InvalidInput for a bad or taken name.
        """
        from shared.objects import cache
        from shared.objects.mesh_import import import_mesh, write_ply

        path = Path(path).expanduser()
        name = check_label(name if name is not None else _slug(path.stem), "object name")
        split = check_label(split, "split")
        model = import_mesh(path, scale=scale, name=name)  # MeshError before anything is written
        self.mesh_dir.mkdir(parents=True, exist_ok=True)
        with self._locked():
            records = self._read_records()
            taken = {e.id for e in self.builtin()} | {e.name for e in self.builtin()}
            taken |= {r["id"] for r in records} | {r["name"] for r in records}
            if name in taken:
                raise InvalidInput(f"an object named {name!r} already exists; choose another --name")
            object_id = f"usr-{name}"
            if object_id in taken:
                raise InvalidInput(f"an object with id {object_id!r} already exists; choose another --name")
            mesh_path = self.mesh_dir / f"{object_id}.ply"
            try:
                with atomic_path(mesh_path) as tmp:
                    write_ply(model.mesh, tmp)
                record = {
                    "id": object_id,
                    "name": name,
                    "split": split,
                    "mesh": f"meshes/{mesh_path.name}",
                    "origin": str(path.resolve()),
                    "origin_scale": float(scale),
                }
                self._write_records(records + [record])
            except BaseException:
                if not any(r["id"] == object_id for r in self._read_records()):
                    mesh_path.unlink(missing_ok=True)
                raise
        entry = self._entry_from_record(record)
        # prime the cache with what load() builds from the stored copy, keeping the report of
        # the import of the original file
        stored = import_mesh(entry.path, entry.scale, entry.name, id=entry.id, source="user", split=split)
        report = {**model.report, "stored_as": "ply", "faces": stored.report["faces"],
                  "vertices": stored.report["vertices"]}
        key = cache.cache_key(entry.path, entry.scale)
        cache.write_cached(replace(stored, report=report), key, self.home)
        return entry

    def remove(self, id_or_name: str) -> ObjectEntry:
        """Remove a user-added object (its record, stored mesh and cache). Built-ins cannot be removed."""
        from shared.objects import cache

        entry = self.get(id_or_name)
        if entry.source != "user":
            raise InvalidInput(f"{entry.id} is a built-in object and cannot be removed")
        with self._locked():
            records = [r for r in self._read_records() if r["id"] != entry.id]
            self._write_records(records)
            entry.path.unlink(missing_ok=True)
        for file in cache.cache_dir(entry.id, self.home).iterdir():
            file.unlink(missing_ok=True)
        return entry

    # ------------------------------------------------------------------ storage
    def _read_records(self) -> list[dict]:
        if not self.file.is_file():
            return []
        try:
            data = json.loads(self.file.read_text())
            records = data["objects"]
            if not isinstance(records, list):
                raise TypeError("objects is not a list")
        except (ValueError, KeyError, TypeError) as exc:
            raise InvalidInput(
                f"the catalogue file {self.file} is damaged ({exc}); fix or remove it"
            ) from None
        return records

    def _write_records(self, records: list[dict]) -> None:
        self.dir.mkdir(parents=True, exist_ok=True)
        text = json.dumps({"version": _CATALOGUE_VERSION, "objects": records}, indent=2)
        atomic_write_text(self.file, text)

    @contextlib.contextmanager
    def _locked(self) -> Iterator[None]:
        self.dir.mkdir(parents=True, exist_ok=True)
        with open(self.dir / ".lock", "w") as handle:
            fcntl.flock(handle, fcntl.LOCK_EX)
            try:
                yield
            finally:
                fcntl.flock(handle, fcntl.LOCK_UN)

    def _entry_from_record(self, record: dict) -> ObjectEntry:
        return ObjectEntry(
            id=record["id"],
            name=record["name"],
            source="user",
            split=record["split"],
            path=self.dir / record["mesh"],
            scale=1.0,
            origin=record.get("origin"),
        )


# ---------------------------------------------------------------------- folders


def folder_entries(folder: Path) -> list[ObjectEntry]:
    """Ad hoc entries (split ``test``, source ``folder``) for the meshes of ``folder`` (not recursive)."""
    from shared.objects import cache

    folder = Path(folder)
    files = sorted(p for p in folder.iterdir() if p.is_file() and p.suffix.lower() in SUPPORTED_SUFFIXES)
    referenced: set[Path] = set()
    for urdf in (p for p in files if p.suffix.lower() == ".urdf"):
        with contextlib.suppress(Exception):
            referenced |= {f.resolve() for f in cache.source_files(urdf)[1:]}
    stems = {p.stem for p in files}
    chosen = []
    for file in files:
        if file.resolve() in referenced:
            continue
        base = re.split(r"_collision", file.stem, maxsplit=1)[0]
        if base != file.stem and base in stems:
            continue  # X_collision_vhacd.stl next to X.obj: the collision proxy of X
        chosen.append(file)
    if not chosen:
        raise NotFound(f"folder {folder} holds no OBJ, STL, PLY or URDF files")
    return [_adhoc_entry(f, folder) for f in chosen]


def _adhoc_entry(file: Path, folder: Path) -> ObjectEntry:
    prefix = _slug(folder.resolve().name) or "dir"
    return ObjectEntry(
        id=f"{prefix}-{_slug(file.stem)}",
        name=_slug(file.stem),
        source="folder",
        split="test",
        path=file.resolve(),
        scale=1.0,
    )


def _glob(text: str, pattern: str) -> bool:
    return fnmatch.fnmatchcase(text, pattern)


def _slug(text: str) -> str:
    return re.sub(r"[^A-Za-z0-9_.+-]", "_", text).strip("._-+") or "object"


def _closest(query: str, entries: list[ObjectEntry]) -> str:
    names = [e.id for e in entries] + [e.name for e in entries] + sorted({e.split for e in entries})
    close = difflib.get_close_matches(query, names, n=5, cutoff=0.5)
    return f"; closest: {', '.join(dict.fromkeys(close))}" if close else ""
