"""The model registry: every trained model, its weights and its metadata.

A registry root is a local folder (default ``DEPTHGRASP_HOME/models``) or an
fsspec URL (``s3://bucket/models``). Layout, one folder per model id::

    ROOT/ID/record.json      ModelRecord (arch, config, datasets, metrics, created, code version, status)
    ROOT/ID/model.pt         final weights {"arch", "net_kwargs", "rotation", "state_dict"}
    ROOT/ID/checkpoint.pt    last epoch's checkpoint (model + optimizer + epoch + RNG), for --resume
    ROOT/ID/log.csv          one row per epoch

Every file is written atomically: a temporary name then a rename on local
disks, a single PUT on object stores. Readers never see half a file.

Never touching what is not ours: a model folder that has no ``record.json`` yet is written only when it
is absent or empty (the record is always written first; a folder with anyone else's file, even one named
``model.pt``, is refused);
:meth:`ModelRegistry.remove` deletes only those files of a folder whose record parses, and the folder
itself only when nothing else is left in it.
"""

from __future__ import annotations

import io
import json
import os
import secrets
import subprocess
from datetime import UTC, datetime
from functools import lru_cache
from pathlib import Path
from typing import TYPE_CHECKING, Any, Literal

import fsspec
from pydantic import BaseModel, ConfigDict, Field

from shared.errors import InvalidInput, NotFound, StoreError
from shared.fileio import atomic_write_bytes

if TYPE_CHECKING:
    from torch import nn

RECORD = "record.json"
MODEL = "model.pt"
CHECKPOINT = "checkpoint.pt"
LOG = "log.csv"
OWNED_FILES = (RECORD, MODEL, CHECKPOINT, LOG)  # the only files the registry writes in ROOT/ID


def _is_owned_name(name: str) -> bool:
    """A file the registry writes in a model folder: a named file or its temporary (``.NAME.xxxx.tmp``)."""
    return name in OWNED_FILES or (name.startswith(".") and name.endswith(".tmp")
                                   and any(name.startswith(f".{f}.") for f in OWNED_FILES))


class ModelRecord(BaseModel):
    """Metadata of one model. ``metrics``: the last validation (``val_pos_mm``, ``val_rot_deg``,
    ``val_loss``, ``baseline_pos_mm``, ...); ``datasets``: one dict per store (url, id, samples)."""

    model_config = ConfigDict(frozen=True, extra="ignore")

    id: str
    arch: str
    rotation: str = "rpy"
    net_kwargs: dict[str, Any] = Field(default_factory=dict)
    num_parameters: int = 0
    config: dict[str, Any] = Field(default_factory=dict)
    datasets: list[dict[str, Any]] = Field(default_factory=list)
    metrics: dict[str, float] = Field(default_factory=dict)
    history: list[dict[str, float]] = Field(default_factory=list)
    split: dict[str, Any] = Field(default_factory=dict)
    label_mean: list[float] = Field(default_factory=list)
    epochs_done: int = 0
    status: Literal["running", "complete"] = "running"
    created: str = ""
    updated: str = ""
    code_version: str = ""


def now_iso() -> str:
    """Current UTC time, ISO 8601 with seconds."""
    return datetime.now(UTC).isoformat(timespec="seconds")


def new_model_id(arch: str) -> str:
    """A fresh, sortable id: ``ARCH-YYYYmmdd-HHMMSS-xxxx``."""
    return f"{arch}-{datetime.now(UTC).strftime('%Y%m%d-%H%M%S')}-{secrets.token_hex(2)}"


@lru_cache
def code_version() -> str:
    """``shared.__version__`` plus the git commit of the source tree when it is a checkout."""
    import shared

    version = shared.__version__
    try:
        out = subprocess.run(
            ["git", "rev-parse", "--short", "HEAD"],
            cwd=Path(__file__).resolve().parent,
            capture_output=True,
            text=True,
            timeout=5,
        )
        if out.returncode == 0 and out.stdout.strip():
            version += f"+g{out.stdout.strip()}"
    except (OSError, subprocess.SubprocessError):
        pass
    return version


def default_root() -> str:
    """The default registry root: ``DEPTHGRASP_HOME/models``."""
    from shared.home import subdir

    return str(subdir("models"))


def _storage_options(url: str) -> dict[str, Any]:
    """fsspec options for ``url``: the S3 settings of the sample stores (``DEPTHGRASP_S3_*``)."""
    if not url.startswith("s3://"):
        return {}
    from shared.store.location import S3Settings, s3_checksum_compat

    s3_checksum_compat()
    return S3Settings().storage_options()


class ModelRegistry:
    """Models under ``root`` (folder or fsspec URL; None = ``DEPTHGRASP_HOME/models``)."""

    def __init__(self, root: str | os.PathLike | None = None):
        self.root = str(root) if root is not None else default_root()
        self.fs, self._base = fsspec.core.url_to_fs(self.root, **_storage_options(self.root))
        self.local = "file" in (
            self.fs.protocol if isinstance(self.fs.protocol, tuple) else (self.fs.protocol,)
        )
        if self.local:
            Path(self._base).mkdir(parents=True, exist_ok=True)

    # ---- paths and atomic IO -------------------------------------------------------------
    def path(self, model_id: str, name: str = "") -> str:
        """fsspec path of ``name`` inside model ``model_id``'s folder."""
        _check_id(model_id)
        return "/".join(p for p in (self._base.rstrip("/"), model_id, name) if p)

    def _folder_entries(self, model_id: str) -> list[str]:
        """Names in ``ROOT/ID`` ([] when it does not exist)."""
        try:
            names = self.fs.ls(self.path(model_id), detail=False)
        except (FileNotFoundError, NotADirectoryError):
            return []
        base = self.path(model_id).rstrip("/") + "/"
        out = [str(n)[len(base):] if str(n).startswith(base) else str(n).rsplit("/", 1)[-1] for n in names]
        return sorted(n.strip("/") for n in out if n.strip("/"))

    def _claim(self, model_id: str) -> None:
        """Refuse to write into ``ROOT/ID`` when it holds files the registry did not write (no record yet)."""
        if self.fs.exists(self.path(model_id)) and not self.fs.isdir(self.path(model_id)):
            raise StoreError(f"{self.path(model_id)} is a file, not a model folder; choose another model id")
        # the record is always written first, so a folder without one may hold only our temporary files:
        # a user's own model.pt or log.csv there is not ours either
        foreign = [n for n in self._folder_entries(model_id) if not (_is_owned_name(n) and n.startswith("."))]
        if foreign:
            raise StoreError(f"the folder of model {model_id!r} in {self.root} holds files that are not a "
                             f"depthgrasp model ({', '.join(foreign[:5])}); it is never written into: choose "
                             "another --model-id or --out")

    def write_bytes(self, model_id: str, name: str, data: bytes) -> None:
        """Write ``data`` to ``ROOT/ID/name`` atomically (never into a folder holding anyone else's file)."""
        target = self.path(model_id, name)
        if not self.exists(model_id, RECORD):
            self._claim(model_id)
        if self.local:
            folder = Path(target).parent
            folder.mkdir(parents=True, exist_ok=True)
            atomic_write_bytes(target, data, fsync=True)
        else:
            self.fs.pipe_file(target, data)  # one PUT: the object appears whole or not at all

    def read_bytes(self, model_id: str, name: str) -> bytes:
        """Contents of ``ROOT/ID/name``; NotFound when missing."""
        target = self.path(model_id, name)
        try:
            return self.fs.cat_file(target)
        except FileNotFoundError:
            raise NotFound(f"model {model_id!r} has no {name} in the registry at {self.root}") from None

    def exists(self, model_id: str, name: str = RECORD) -> bool:
        return self.fs.exists(self.path(model_id, name))

    def save_torch(self, model_id: str, name: str, obj: Any) -> None:
        """``torch.save(obj)`` to ``ROOT/ID/name`` atomically."""
        import torch

        buf = io.BytesIO()
        torch.save(obj, buf)
        self.write_bytes(model_id, name, buf.getvalue())

    def load_torch(self, model_id: str, name: str) -> Any:
        """Load a file written by :meth:`save_torch` (tensors, numbers, strings, lists, dicts only)."""
        import torch

        return torch.load(io.BytesIO(self.read_bytes(model_id, name)), map_location="cpu", weights_only=True)

    # ---- records -------------------------------------------------------------------------
    def save_record(self, record: ModelRecord) -> None:
        record = record.model_copy(update={"updated": now_iso()})
        self.write_bytes(record.id, RECORD, record.model_dump_json(indent=2).encode())

    def get(self, model_id: str) -> ModelRecord:
        """The record of ``model_id``; NotFound when it is not registered."""
        try:
            data = json.loads(self.read_bytes(model_id, RECORD))
        except NotFound:
            raise NotFound(f"no model {model_id!r} in the registry at {self.root}") from None
        except json.JSONDecodeError as exc:
            raise StoreError(f"the record of model {model_id!r} is corrupt: {exc}") from None
        return ModelRecord.model_validate(data)

    def list(self, status: str | None = None) -> list[ModelRecord]:
        """Every record (oldest first), optionally only those with ``status``."""
        try:
            entries = self.fs.ls(self._base, detail=False)
        except FileNotFoundError:
            return []
        records = []
        for entry in entries:
            model_id = entry.rstrip("/").rsplit("/", 1)[-1]
            if model_id.startswith(".") or not self.exists(model_id):
                continue
            try:
                rec = self.get(model_id)
            except StoreError:
                continue
            if status is None or rec.status == status:
                records.append(rec)
        return sorted(records, key=lambda r: (r.created, r.id))

    def newest(self, status: str | None = "complete") -> ModelRecord | None:
        records = self.list(status)
        return records[-1] if records else None

    def remove(self, model_id: str) -> dict:
        """Delete model ``model_id``: only the registry's files of a folder whose record parses.

        ``NotFound`` when there is no such model, :class:`StoreError` (nothing deleted) when its record is
        unreadable. Returns ``{"model_id", "removed": files deleted, "kept": other names left in place}``;
        the folder goes too when nothing else is in it.
        """
        self.get(model_id)  # NotFound / StoreError: nothing deleted
        removed = 0
        for name in self._folder_entries(model_id):
            if _is_owned_name(name) and name != RECORD:
                self.fs.rm_file(self.path(model_id, name))
                removed += 1
        self.fs.rm_file(self.path(model_id, RECORD))  # last: a half-done removal is still a model
        removed += 1
        kept = self._folder_entries(model_id)
        if self.local and not kept:
            try:
                os.rmdir(self.path(model_id))
            except OSError:
                pass
        return {"model_id": model_id, "removed": removed, "kept": kept}

    # ---- models --------------------------------------------------------------------------
    def save_model(self, record: ModelRecord, state_dict: dict) -> None:
        """Write the final weights of ``record``'s model."""
        self.save_torch(
            record.id,
            MODEL,
            {
                "arch": record.arch,
                "net_kwargs": record.net_kwargs,
                "rotation": record.rotation,
                "state_dict": state_dict,
            },
        )

    def load(self, model_id: str) -> tuple[nn.Module, ModelRecord]:
        """``(module, record)``: the network in eval mode on the CPU, and its record.

        Uses the final weights, or the last checkpoint of a run still in progress.
        """
        record = self.get(model_id)
        if self.exists(model_id, MODEL):
            state = self.load_torch(model_id, MODEL)["state_dict"]
        elif self.exists(model_id, CHECKPOINT):
            state = self.load_torch(model_id, CHECKPOINT)["model"]
        else:
            raise NotFound(f"model {model_id!r} has no weights yet (no {MODEL} or {CHECKPOINT})")
        return module_from_state(record.arch, record.rotation, record.net_kwargs, state), record


def module_from_state(arch: str, rotation: str, net_kwargs: dict, state_dict: dict) -> nn.Module:
    """Build network ``arch`` and load ``state_dict`` into it (eval mode, CPU)."""
    from training.nets import build_net

    net = build_net(arch, rotation=rotation, **net_kwargs)
    try:
        net.load_state_dict(state_dict)
    except RuntimeError as exc:
        raise StoreError(f"weights do not fit the {arch} network: {str(exc).splitlines()[0]}") from None
    return net.eval()


def _check_id(model_id: str) -> None:
    if (
        not isinstance(model_id, str)
        or not model_id
        or "/" in model_id
        or "\\" in model_id
        or model_id.startswith(".")
    ):
        raise InvalidInput(f"bad model id {model_id!r}")
