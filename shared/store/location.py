"""Where a sample store lives: a local directory or ``s3://bucket/prefix``.

S3 settings come from the environment (``DEPTHGRASP_S3_ENDPOINT``, ``DEPTHGRASP_S3_KEY``,
``DEPTHGRASP_S3_SECRET``, ``DEPTHGRASP_S3_REGION``, ``DEPTHGRASP_S3_ANON``) through
:class:`S3Settings`. Every process opens its own filesystem objects: fsspec/s3fs async
filesystems are not fork-safe, so never share a :class:`StoreLocation`'s opened store
across processes (build one per process from the URL string).
"""

from __future__ import annotations

import os
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from pydantic_settings import BaseSettings, SettingsConfigDict

from shared.errors import InvalidInput, StoreError


class S3Settings(BaseSettings):
    """S3-compatible object store settings (env prefix ``DEPTHGRASP_S3_``)."""

    model_config = SettingsConfigDict(env_prefix="DEPTHGRASP_S3_", frozen=True)

    endpoint: str | None = None
    key: str | None = None
    secret: str | None = None
    region: str | None = None
    anon: bool = False

    def storage_options(self) -> dict[str, Any]:
        """Keyword arguments for ``s3fs.S3FileSystem``."""
        opts: dict[str, Any] = {"anon": self.anon}
        if self.key is not None:
            opts["key"] = self.key
        if self.secret is not None:
            opts["secret"] = self.secret
        client: dict[str, Any] = {}
        if self.endpoint:
            client["endpoint_url"] = self.endpoint
        if self.region:
            client["region_name"] = self.region
        if client:
            opts["client_kwargs"] = client
        return opts


def s3_checksum_compat() -> None:
    """Ask botocore (>= 1.36) for checksums only when required: some S3-compatible servers reject them."""
    os.environ.setdefault("AWS_REQUEST_CHECKSUM_CALCULATION", "when_required")
    os.environ.setdefault("AWS_RESPONSE_CHECKSUM_VALIDATION", "when_required")


@dataclass(frozen=True)
class StoreLocation:
    """A parsed store URL. ``kind`` is ``"local"`` or ``"s3"``; ``root`` is the path inside the filesystem."""

    url: str
    kind: str
    root: str

    @classmethod
    def parse(cls, url: str | os.PathLike) -> StoreLocation:
        text = os.fspath(url).strip()
        if not text:
            raise InvalidInput("store URL is empty")
        if text.startswith("s3://"):
            rest = text[len("s3://") :].strip("/")
            if not rest or rest.startswith("/"):
                raise InvalidInput(f"S3 store URL needs a bucket: {text!r} (use s3://bucket/prefix)")
            return cls(f"s3://{rest}", "s3", rest)
        if "://" in text and not text.startswith("file://"):
            scheme = text.split("://", 1)[0]
            raise InvalidInput(f"unsupported store URL scheme {scheme!r} (use a local path or s3://bucket/prefix)")
        if text.startswith("file://"):
            text = text[len("file://") :]
        path = Path(text).expanduser().absolute()
        if path.exists() and not path.is_dir():
            raise InvalidInput(f"store location {path} is a file, not a directory")
        return cls(str(path), "local", str(path))

    @classmethod
    def of(cls, where: StoreLocation | str | os.PathLike) -> StoreLocation:
        """``where`` itself when it is parsed already, else :meth:`parse` of it: library functions take
        either, and pass the parsed location on (a path is parsed once per call chain, not per function)."""
        return where if isinstance(where, StoreLocation) else cls.parse(where)

    @property
    def bucket(self) -> str | None:
        return self.root.split("/", 1)[0] if self.kind == "s3" else None

    def filesystem(self):
        """A fresh fsspec filesystem for this location (one per process)."""
        import fsspec

        if self.kind == "local":
            return fsspec.filesystem("file")
        s3_checksum_compat()
        import s3fs

        return s3fs.S3FileSystem(**S3Settings().storage_options())

    def zarr_store(self, read_only: bool = False):
        """A zarr v3 store object for this location."""
        if self.kind == "local":
            from zarr.storage import LocalStore

            return LocalStore(self.root, read_only=read_only)
        s3_checksum_compat()
        from zarr.storage import FsspecStore

        return FsspecStore.from_url(
            f"s3://{self.root}", storage_options=S3Settings().storage_options(), read_only=read_only
        )

    def join(self, *parts: str) -> str:
        """Filesystem path of ``parts`` below the store root."""
        return "/".join([self.root.rstrip("/"), *parts])

    def exists(self) -> bool:
        """True when the store's root group metadata exists; StoreError when the location is unreachable."""
        try:
            return bool(self.filesystem().exists(self.join("zarr.json")))
        except FileNotFoundError:
            return False
        except Exception as exc:  # credentials, network, permissions: report, never a traceback
            raise StoreError(f"cannot access the store location {self.url}: "
                             f"{type(exc).__name__}: {exc}") from exc
