"""Planned grasps cached per (object, hand, planner config, count, seed) under ``HOME/cache/grasps``.

A dataset run calls :func:`planned_grasps` for every sample of an object; the first call plans and
writes ``<object>-<hand>-<planner>-<digest>.json`` atomically, later calls read it back. The digest
covers the object's mesh (vertices and faces), the hand description, the planner name and config,
``count`` and ``seed``, so any change plans afresh.
"""

from __future__ import annotations

import hashlib
import json
import re
from pathlib import Path

import numpy as np

from shared.grasping.grasp import Grasp
from shared.grasping.planners import get_planner, planner_config

CACHE_VERSION = 1


def _mesh_digest(obj) -> str:
    h = hashlib.sha1()
    h.update(np.ascontiguousarray(obj.mesh.vertices, dtype=np.float64).tobytes())
    h.update(np.ascontiguousarray(obj.mesh.faces, dtype=np.int64).tobytes())
    return h.hexdigest()


def cache_path(obj, hand, planner: str, count: int, seed: int, config=None) -> Path:
    """Where the grasps of this (object, hand, planner config, count, seed) are cached."""
    from shared.home import subdir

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
    return subdir("cache", "grasps") / f"{safe}-{hand.name}-{planner}-{digest}.json"


def planned_grasps(
    obj, hand, planner: str = "approach", count: int = 250, seed: int = 0, config=None
) -> list[Grasp]:
    """Force-closure grasps of ``obj`` for ``hand`` (planned once, then read from the cache)."""
    from shared.grasping.planners.base import check_inputs

    check_inputs(obj, hand, count)
    path = cache_path(obj, hand, planner, count, seed, config)
    if path.is_file():
        try:
            data = json.loads(path.read_text())
            return [Grasp.from_dict(g) for g in data["grasps"]]
        except (ValueError, KeyError, TypeError, OSError):
            pass  # a damaged cache file is replanned and overwritten
    result = get_planner(planner, config).run(obj, hand, count, np.random.default_rng(seed))
    payload = {
        "object": str(obj.id),
        "hand": hand.name,
        "planner": planner,
        "count": int(count),
        "seed": int(seed),
        "attempts": result.attempts,
        "seconds": round(result.seconds, 3),
        "stats": result.stats,
        "config": planner_config(planner, config).model_dump(mode="json"),
        "grasps": [g.to_dict() for g in result.grasps],
    }
    tmp = path.with_name(path.name + ".tmp")
    tmp.write_text(json.dumps(payload))
    tmp.replace(path)
    return result.grasps


def plan_object(
    object_id: str,
    hand: str = "panda",
    planner: str = "approach",
    count: int = 250,
    seed: int = 0,
    config=None,
) -> dict:
    """Plan (or read from the cache) the grasps of catalogue object ``object_id`` for hand ``hand``.

    The entry point of the ``depthgrasp.plan_object`` task; returns a JSON-ready summary
    ``{"object", "hand", "planner", "count", "seed", "grasps", "cache"}`` (``grasps``: how many).
    """
    from shared.hands import load_hand
    from shared.objects.catalogue import Catalogue

    h = load_hand(hand)
    obj = Catalogue().load(object_id)
    grasps = planned_grasps(obj, h, planner=planner, count=count, seed=seed, config=config)
    return {
        "object": obj.id,
        "hand": h.name,
        "planner": planner,
        "count": int(count),
        "seed": int(seed),
        "grasps": len(grasps),
        "cache": cache_path(obj, h, planner, count, seed, config).name,
    }
