"""Grasp quality from contacts: Ferrari-Canny L1 epsilon and its object-wrench-space normalisation.

The torque scale is ``1 / max_radius`` (GraspIt's choice: distance from the centre of mass to the
farthest vertex) unless the config fixes one; outputs name it (``torque_scale_name``).
The normalised quality is ``eps(grasp wrench space) / eps(object wrench space)``, the object wrench
space being built, like Simox's, from contacts at ``ows_samples`` random surface points (area-
weighted, fixed seed 0) with the face normals; it is computed once per (object mesh, config) and
cached in memory and under ``HOME/cache/objects/<object id>/``.
"""

from __future__ import annotations

import hashlib
import json
from dataclasses import dataclass

import numpy as np

from shared.fileio import atomic_write_text
from shared.grasping.config import EvalConfig
from shared.grasping.contacts import Contacts
from shared.grasping.wrench import contact_wrenches, hull_epsilon

_OWS_MEMO: dict[tuple, float] = {}


@dataclass(frozen=True)
class Quality:
    """epsilon (wrench units), force_closure, normalised epsilon, torque scale (1/m) and its name."""

    epsilon: float
    force_closure: bool
    normalized: float
    torque_scale: float
    torque_scale_name: str


def sample_surface(mesh, count: int, rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray]:
    """``count`` area-weighted random surface points (count, 3) and their face normals (count, 3)."""
    areas = np.asarray(mesh.area_faces, dtype=float)
    faces = rng.choice(len(areas), size=count, p=areas / areas.sum())
    r = rng.random((count, 2))
    flip = r.sum(axis=1) > 1
    r[flip] = 1 - r[flip]
    tri = np.asarray(mesh.triangles)[faces]
    pts = tri[:, 0] + r[:, :1] * (tri[:, 1] - tri[:, 0]) + r[:, 1:] * (tri[:, 2] - tri[:, 0])
    return pts, np.asarray(mesh.face_normals)[faces]


def _ows_key(obj, config: EvalConfig) -> tuple[str, dict]:
    ts, name = config.torque_scale_for(obj.mass.max_radius)
    spec = {
        "mu": config.mu,
        "num_edges": config.num_edges,
        "torque_scale": ts,
        "soft_gamma": config.soft_gamma,
        "samples": config.ows_samples,
        "faces": int(len(obj.mesh.faces)),
        "com": [round(float(v), 9) for v in obj.mass.center_of_mass],
    }
    digest = hashlib.sha1(json.dumps(spec, sort_keys=True).encode()).hexdigest()[:16]
    return digest, spec


def object_wrench_epsilon(obj, config: EvalConfig | None = None) -> float:
    """Epsilon of the object wrench space of ``obj`` (cached in memory and on disk)."""
    from shared.home import subdir

    config = config or EvalConfig()
    digest, spec = _ows_key(obj, config)
    memo_key = (obj.id, digest)
    if memo_key in _OWS_MEMO:
        return _OWS_MEMO[memo_key]
    path = subdir("cache", "objects", str(obj.id)) / f"ows-{digest}.json"
    if path.is_file():
        try:
            value = float(json.loads(path.read_text())["epsilon"])
            _OWS_MEMO[memo_key] = value
            return value
        except (ValueError, KeyError, OSError):
            pass  # unreadable cache entry: recompute and overwrite
    pts, nrm = sample_surface(obj.mesh, config.ows_samples, np.random.default_rng(0))
    w = contact_wrenches(
        pts,
        nrm,
        obj.mass.center_of_mass,
        config.mu,
        config.num_edges,
        spec["torque_scale"],
        soft_gamma=config.soft_gamma,
    )
    value = hull_epsilon(w)
    atomic_write_text(path, json.dumps({"epsilon": value, "spec": spec}))
    _OWS_MEMO[memo_key] = value
    return value


def grasp_wrenches(obj, contacts: Contacts, config: EvalConfig, torque_scale: float) -> np.ndarray:
    """Wrenches (n * num_edges, 6) of ``contacts`` (object frame) about ``obj``'s centre of mass."""
    return contact_wrenches(
        contacts.points,
        contacts.normals,
        obj.mass.center_of_mass,
        config.mu,
        config.num_edges,
        torque_scale,
        soft_gamma=config.soft_gamma,
    )


def grasp_quality(
    obj, contacts: Contacts, config: EvalConfig | None = None, normalize: bool = True
) -> Quality:
    """Quality of ``contacts`` (object frame) on ``obj`` about its centre of mass."""
    config = config or EvalConfig()
    ts, name = config.torque_scale_for(obj.mass.max_radius)
    if len(contacts) == 0:
        return Quality(0.0, False, 0.0, ts, name)
    eps = hull_epsilon(grasp_wrenches(obj, contacts, config, ts))
    normalized = 0.0
    if normalize and eps > 0:
        ows = object_wrench_epsilon(obj, config)
        normalized = eps / ows if ows > 0 else 0.0
    return Quality(eps, eps > 0, normalized, ts, name)
