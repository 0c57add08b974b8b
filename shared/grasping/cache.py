"""Planned grasps cached per (object, hand, planner config, count, seed), in a local folder or on S3.

A dataset run calls :func:`planned_grasps` for every object; the first call plans and writes
``<object>-<hand>-<planner>-<digest>.json`` (atomically on a local folder, one PUT on S3), later calls read it
back. The digest covers the object's mesh (vertices and faces), the hand description, the planner name and
config, ``count`` and ``seed``, so any change plans afresh.

Where: ``cache_url`` (a folder or ``s3://bucket/prefix``; the generation service uses
``STORE_ROOT/plan-cache`` so that every machine reads the same plans), else ``DEPTHGRASP_PLAN_CACHE``,
else ``HOME/cache/grasps``.

Determinism: poses are stored at full float64 precision (JSON floats round-trip exactly) and a fresh plan
returns the grasps *as read back from the payload it wrote*, so a cold and a warm cache give bit-identical
poses (version 1 rounded to 9 decimals and returned the unrounded plan: up to 6e-8 apart).
"""

from __future__ import annotations

import hashlib
import json
import os
import re
from typing import TYPE_CHECKING, Any

import numpy as np

from shared.fileio import atomic_write_bytes
from shared.grasping.grasp import Grasp
from shared.grasping.planners import PlannerConfig, get_planner, planner_config
from shared.grasping.planners.base import ProgressFn
from shared.typed import ObjectLike

if TYPE_CHECKING:
    from shared.hands.hand import Hand

#: a planner config as the cache functions take it: the model, a dict of its fields, or None (defaults)
ConfigArg = PlannerConfig | dict[str, Any] | None

CACHE_VERSION = 2


def _mesh_digest(obj: ObjectLike) -> str:
    h = hashlib.sha1()
    h.update(np.ascontiguousarray(obj.mesh.vertices, dtype=np.float64).tobytes())
    h.update(np.ascontiguousarray(obj.mesh.faces, dtype=np.int64).tobytes())
    return h.hexdigest()


def default_cache_url() -> str:
    """``DEPTHGRASP_PLAN_CACHE`` when set, else the local folder ``HOME/cache/grasps``."""
    env = os.environ.get("DEPTHGRASP_PLAN_CACHE")
    if env:
        return env
    from shared.home import subdir

    return str(subdir("cache", "grasps"))


def cache_name(
    obj: ObjectLike, hand: Hand, planner: str, count: int, seed: int, config: ConfigArg = None
) -> str:
    """The cache file name of this (object, hand, planner config, count, seed): the key, as before."""
    cfg = planner_config(planner, config)
    key = {
        "version": CACHE_VERSION,
        "object": str(obj.id),
        "mesh": _mesh_digest(obj),
        "hand": hand.name,
        "hand_description": hashlib.sha1(hand.description.to_yaml().encode()).hexdigest(),
        "planner": planner,
        "config": cfg.model_dump(mode="json"),
        "count": int(count),
        "seed": int(seed),
    }
    digest = hashlib.sha1(json.dumps(key, sort_keys=True).encode()).hexdigest()[:20]
    safe = re.sub(r"[^A-Za-z0-9_.-]+", "_", str(obj.id))[:80]
    return f"{safe}-{hand.name}-{planner}-{digest}.json"


class PlanCache:
    """A folder of cached plans addressed by URL (local path or ``s3://``); one filesystem per process."""

    def __init__(self, url: str | None = None) -> None:
        from shared.store.location import StoreLocation

        self.location = StoreLocation.parse(url or default_cache_url())
        self.url = self.location.url
        self._fs: Any = None

    @property
    def fs(self) -> Any:
        """The fsspec filesystem of the cache folder (opened on first use)."""
        if self._fs is None:
            self._fs = self.location.filesystem()
        return self._fs

    def path(self, name: str) -> str:
        return self.location.join(name)

    def read(self, name: str) -> dict[str, Any] | None:
        """The cached payload ``name``, or None when absent or damaged (a damaged file is replanned)."""
        try:
            data = json.loads(self.fs.cat_file(self.path(name)))
        except (FileNotFoundError, ValueError, UnicodeDecodeError):
            return None
        return data if isinstance(data, dict) and isinstance(data.get("grasps"), list) else None

    def write(self, name: str, payload: dict[str, Any]) -> None:
        text = json.dumps(payload).encode()
        path = self.path(name)
        if self.location.kind == "local":
            os.makedirs(self.location.root, exist_ok=True)
            atomic_write_bytes(path, text)
        else:
            self.fs.pipe_file(path, text)


def cache_path(obj: ObjectLike, hand: Hand, planner: str, count: int, seed: int, config: ConfigArg = None,
               cache_url: str | None = None) -> str:
    """Where the grasps of this (object, hand, planner config, count, seed) are cached (a path string)."""
    return PlanCache(cache_url).path(cache_name(obj, hand, planner, count, seed, config))


def _grasp_record(g: Grasp) -> dict[str, Any]:
    record = g.to_dict()
    record["pose"] = np.asarray(g.pose, dtype=np.float64).tolist()  # full precision: exact round trip
    return record


def _grasps_from(data: dict[str, Any]) -> list[Grasp]:
    return [Grasp.from_dict(g) for g in data["grasps"]]


def planned_grasps(
    obj: ObjectLike, hand: Hand, planner: str = "approach", count: int = 250, seed: int = 0,
    config: ConfigArg = None, cache_url: str | None = None, progress: ProgressFn | None = None,
) -> list[Grasp]:
    """Force-closure grasps of ``obj`` for ``hand`` (planned once, then read from the cache at ``cache_url``).

    A fresh plan returns exactly what a later read of the cache returns (bit-identical poses).
    ``progress(found, count)`` while planning (see :class:`shared.grasping.planners.base.PlannerBase.run`);
    not called on a cache hit.
    """
    from shared.grasping.planners.base import check_inputs

    check_inputs(obj, hand, count)
    cache = PlanCache(cache_url)
    name = cache_name(obj, hand, planner, count, seed, config)
    data = cache.read(name)
    if data is not None:
        try:
            return _grasps_from(data)
        except (ValueError, KeyError, TypeError):
            pass  # a damaged cache file is replanned and overwritten
    result = get_planner(planner, config).run(obj, hand, count, np.random.default_rng(seed), progress)
    payload = {
        "version": CACHE_VERSION,
        "object": str(obj.id),
        "hand": hand.name,
        "planner": planner,
        "count": int(count),
        "seed": int(seed),
        "attempts": result.attempts,
        "seconds": round(result.seconds, 3),
        "stats": result.stats,
        "config": planner_config(planner, config).model_dump(mode="json"),
        "grasps": [_grasp_record(g) for g in result.grasps],
    }
    payload = json.loads(json.dumps(payload))  # what a reader of the file gets
    cache.write(name, payload)
    return _grasps_from(payload)


def plan_object(
    object_id: str,
    hand: str = "panda",
    planner: str = "approach",
    count: int = 250,
    seed: int = 0,
    config: ConfigArg = None,
    cache_url: str | None = None,
) -> dict[str, Any]:
    """Plan (or read from the cache) the grasps of catalogue object ``object_id`` for hand ``hand``.

    The entry point of the ``depthgrasp.plan_object`` task; returns a JSON-ready summary
    ``{"object", "hand", "planner", "count", "seed", "grasps", "cache"}`` (``grasps``: how many).
    """
    from shared.hands import load_hand
    from shared.objects.catalogue import Catalogue

    h = load_hand(hand)
    obj = Catalogue().load(object_id)
    grasps = planned_grasps(obj, h, planner=planner, count=count, seed=seed, config=config,
                            cache_url=cache_url)
    return {
        "object": obj.id,
        "hand": h.name,
        "planner": planner,
        "count": int(count),
        "seed": int(seed),
        "grasps": len(grasps),
        "cache": cache_name(obj, h, planner, count, seed, config),
    }
