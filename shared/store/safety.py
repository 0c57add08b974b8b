"""Never delete what is not ours: what a store location holds, and removing a store key by key.

Rules (shared by ``depthgrasp generate --out/--overwrite``, the generation service, ``DELETE`` endpoints):

* a location is *empty* (missing, an empty folder, an empty S3 prefix), *a store* (its root ``zarr.json`` is a
  group whose attributes :func:`shared.store.schema.is_sample_store` accepts) or *foreign* (anything else:
  a user's folder, a home folder, a Zarr group some other program wrote);
* a store is created only at an empty location, or, with ``overwrite``, over a store;
* a foreign location is refused (:class:`StoreError`, exit 2 in the CLI), with or without ``overwrite``;
* removing a store deletes only the keys the schema names (:data:`~shared.store.schema.OWNED_ARRAYS`, their
  ``c/`` chunk trees, :data:`~shared.store.schema.OWNED_GROUPS` metadata, completion markers), the root
  metadata last (an interrupted removal is still a provable store and can be removed again); any other file
  found inside the store is kept, and so is the folder that holds it. Symbolic links are removed, never
  followed.
"""

from __future__ import annotations

import json
import os
import shutil
from dataclasses import dataclass, field

from shared.errors import NotFound, StoreError
from shared.store import schema
from shared.store.location import StoreLocation

_SHOWN = 5  # entries named in a refusal


@dataclass(frozen=True)
class TargetState:
    """What a location holds: ``kind`` is ``"empty"``, ``"store"`` or ``"foreign"``.

    ``attrs``: the root group attributes (a store); ``entries``: top-level names found (sorted).
    """

    url: str
    kind: str
    attrs: dict = field(default_factory=dict)
    entries: tuple[str, ...] = ()
    reason: str = ""


def inspect_target(location: StoreLocation) -> TargetState:
    """Classify ``location`` (reads at most one listing and the root ``zarr.json``; never writes)."""
    fs = location.filesystem()
    entries = _entries(location, fs)
    if not entries:
        return TargetState(location.url, "empty")
    if schema.ROOT_METADATA not in entries:
        return TargetState(location.url, "foreign", entries=entries, reason="it holds no depthgrasp store")
    try:
        meta = json.loads(fs.cat_file(location.join(schema.ROOT_METADATA)))
    except (OSError, ValueError, UnicodeDecodeError):
        return TargetState(location.url, "foreign", entries=entries, reason="its zarr.json is not readable")
    attrs = meta.get("attributes") if isinstance(meta, dict) and meta.get("node_type") == "group" else None
    if not schema.is_sample_store(attrs):
        return TargetState(location.url, "foreign", entries=entries,
                           reason="it holds a Zarr group without the depthgrasp store attributes")
    return TargetState(location.url, "store", attrs=dict(attrs or {}), entries=entries)


def refusal(state: TargetState) -> str:
    """The message that refuses to write a store at a foreign location."""
    shown = ", ".join(state.entries[:_SHOWN]) + (", ..." if len(state.entries) > _SHOWN else "")
    return (f"{state.url} is not empty and not a depthgrasp sample store ({state.reason}: {shown}); "
            "depthgrasp never deletes, overwrites or mixes in files it did not write (--overwrite replaces "
            "only a depthgrasp sample store): choose a new or empty location")


def prepare_target(location: StoreLocation, overwrite: bool = False) -> TargetState:
    """Make ``location`` ready for a new store: empty it of a store when ``overwrite``; refuse the rest.

    Returns the state found. :class:`StoreError` for a foreign location (always) and for a store without
    ``overwrite``.
    """
    state = inspect_target(location)
    if state.kind == "foreign":
        raise StoreError(refusal(state))
    if state.kind == "store":
        if not overwrite:
            raise StoreError(f"{location.url} already holds a sample store; choose another location or "
                             "overwrite it")
        remove_owned(location)
    return state


def remove_store(url: str) -> dict:
    """Delete the sample store at ``url`` (local folder or ``s3://bucket/prefix``), and nothing else.

    ``NotFound`` when nothing is there; :class:`StoreError` (nothing deleted) unless the location is provably
    a depthgrasp store. Returns ``{"url", "removed": number of files/objects deleted, "kept": names of the
    other entries left in place}``.
    """
    location = StoreLocation.parse(url)
    state = inspect_target(location)
    if state.kind == "empty":
        raise NotFound(f"no sample store at {location.url}")
    if state.kind == "foreign":
        raise StoreError(f"{location.url} is not a depthgrasp sample store ({state.reason}); nothing was "
                         "deleted")
    removed = remove_owned(location)
    kept = [e for e in _entries(location, location.filesystem())]
    if location.kind == "local" and not kept:
        _rmdir(location.root)
    return {"url": location.url, "removed": removed, "kept": kept}


def remove_owned(location: StoreLocation) -> int:
    """Delete the schema's keys under ``location`` (see the module doc); returns how many were deleted.

    The caller has proved the location is a store (:func:`inspect_target`).
    """
    remover = _LocalRemover(location) if location.kind == "local" else _S3Remover(location)
    for array in schema.OWNED_ARRAYS:
        remover.tree(f"{array}/{schema.CHUNK_PREFIX}")
        remover.file(f"{array}/{schema.ROOT_METADATA}")
        remover.folder(array)
    remover.markers()
    for group in schema.OWNED_GROUPS:
        remover.file(f"{group}/{schema.ROOT_METADATA}" if group else schema.ROOT_METADATA)
        if group:
            remover.folder(group)
    return remover.count


def _entries(location: StoreLocation, fs) -> tuple[str, ...]:
    """Top-level names under ``location`` (() when it does not exist)."""
    try:
        if location.kind == "local":
            return tuple(sorted(os.listdir(location.root))) if os.path.isdir(location.root) else ()
        fs.invalidate_cache(location.root)
        names = fs.ls(location.root, detail=False)
    except FileNotFoundError:
        return ()
    except Exception as exc:  # credentials, network, permissions
        raise StoreError(f"cannot access the store location {location.url}: "
                         f"{type(exc).__name__}: {exc}") from exc
    base = location.root.rstrip("/") + "/"
    out = {str(n)[len(base):] if str(n).startswith(base) else str(n).rsplit("/", 1)[-1] for n in names}
    return tuple(sorted(n.strip("/") for n in out if n.strip("/")))


def _rmdir(path: str) -> None:
    try:
        os.rmdir(path)  # only when empty: a user's file keeps its folder
    except OSError:
        pass


class _LocalRemover:
    def __init__(self, location: StoreLocation):
        self.root, self.count = location.root, 0

    def _path(self, key: str) -> str:
        return os.path.join(self.root, *key.split("/"))

    def file(self, key: str) -> None:
        path = self._path(key)
        if os.path.islink(path) or os.path.isfile(path):
            os.unlink(path)
            self.count += 1

    def tree(self, key: str) -> None:
        path = self._path(key)
        if os.path.islink(path) or os.path.isfile(path):
            os.unlink(path)  # a link is removed, never followed
            self.count += 1
        elif os.path.isdir(path):
            self.count += sum(len(files) for _, _, files in os.walk(path))
            shutil.rmtree(path)  # rmtree unlinks links inside without following them

    def folder(self, key: str) -> None:
        path = self._path(key)
        if os.path.isdir(path) and not os.path.islink(path):
            _rmdir(path)

    def markers(self) -> None:
        folder = self._path(schema.MARKER_PREFIX)
        if os.path.isdir(folder) and not os.path.islink(folder):
            for name in os.listdir(folder):
                if schema.is_marker_name(name):
                    self.file(f"{schema.MARKER_PREFIX}/{name}")
            _rmdir(folder)


class _S3Remover:
    def __init__(self, location: StoreLocation):
        self.location, self.fs, self.count = location, location.filesystem(), 0

    def file(self, key: str) -> None:
        path = self.location.join(key)
        try:
            self.fs.rm_file(path)
            self.count += 1
        except FileNotFoundError:
            pass

    def tree(self, key: str) -> None:
        path = self.location.join(key)
        try:
            found = self.fs.find(path)
        except FileNotFoundError:
            return
        if found:
            self.fs.rm(found)
            self.count += len(found)
        self.fs.invalidate_cache(path)

    def folder(self, key: str) -> None:  # S3 has no folders
        pass

    def markers(self) -> None:
        prefix = self.location.join(schema.MARKER_PREFIX)
        try:
            names = self.fs.ls(prefix, detail=False)
        except FileNotFoundError:
            return
        for name in names:
            stem = str(name).rsplit("/", 1)[-1]
            if schema.is_marker_name(stem):
                self.file(f"{schema.MARKER_PREFIX}/{stem}")
        self.fs.invalidate_cache(prefix)
