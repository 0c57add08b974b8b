"""Tiny real sample stores for the training tests: trimesh primitives rendered by pybullet.

Each object gets one fixed grasp ``T_obj_gcp`` (its z axis, 1 cm above the
object's origin); a sample renders the object at a random pose about 0.42 m in
front of the camera and labels it with ``T_cam_obj @ T_obj_gcp`` as
``(x, y, z, roll, pitch, yaw)``, exactly like the generator's label.
"""

from __future__ import annotations

import numpy as np
import trimesh
from scipy.spatial.transform import Rotation

from shared.geometry.pose import make_pose, pose_to_pos_rpy, random_rotation
from shared.store import schema
from shared.store.location import StoreLocation
from shared.store.writer import create_store_arrays, finalize, write_shard


def primitive_meshes() -> list[tuple[str, trimesh.Trimesh]]:
    """Six small closed meshes (metres); the four boxes have no yaw symmetry below 180 degrees."""
    return [
        ("box_c", trimesh.creation.box((0.09, 0.03, 0.05))),
        ("box_d", trimesh.creation.box((0.05, 0.08, 0.02))),
        ("box_a", trimesh.creation.box((0.06, 0.04, 0.10))),
        ("box_b", trimesh.creation.box((0.12, 0.05, 0.03))),
        ("cyl_a", trimesh.creation.cylinder(radius=0.03, height=0.10, sections=24)),
        ("capsule", trimesh.creation.capsule(height=0.08, radius=0.025, count=(12, 12))),
    ]


def write_tiny_store(
    url: str,
    samples_per_object: int = 16,
    shard_size: int = 16,
    num_objects: int = 6,
    seed: int = 0,
    rotate: str = "any",
) -> str:
    """Render ``num_objects`` x ``samples_per_object`` samples into a new store at ``url``; returns the url.

    ``rotate``: "any" (uniform random object rotations) or "tabletop" (yaw in +-90 degrees, tilt up to 20
    degrees: with the asymmetric boxes the label is then a function of the image, so it can be learnt).
    """
    from shared.geometry.camera import CameraIntrinsics
    from shared.rendering.pybullet_renderer import PyBulletRenderer

    camera = CameraIntrinsics()
    renderer = PyBulletRenderer(camera)
    rng = np.random.default_rng(seed)
    meshes = primitive_meshes()[:num_objects]
    n = len(meshes) * samples_per_object
    order = rng.permutation(n)  # samples of all objects interleaved, like a real generator's shards
    obj_of = np.repeat(np.arange(len(meshes)), samples_per_object)[order]
    depth = np.zeros((n, camera.height, camera.width), dtype=np.uint16)
    grasp = np.zeros((n, 6), dtype=np.float32)
    grasp_pose = np.zeros((n, 4, 4), dtype=np.float32)
    object_pose = np.zeros((n, 4, 4), dtype=np.float32)
    T_obj_gcp = make_pose(np.eye(3), [0.0, 0.0, 0.01])
    for i, k in enumerate(obj_of):
        if rotate == "any":
            R = random_rotation(rng)
        else:
            R = Rotation.from_euler(
                "zyx", [rng.uniform(-np.pi / 2, np.pi / 2), *rng.uniform(-0.35, 0.35, 2)]
            ).as_matrix()
        t = np.array([rng.uniform(-0.05, 0.05), rng.uniform(-0.05, 0.05), rng.uniform(0.38, 0.5)])
        T_cam_obj = make_pose(R, t)
        depth[i] = schema.encode_depth(renderer.render(meshes[k][1], T_cam_obj))
        T_cam_gcp = T_cam_obj @ T_obj_gcp
        grasp_pose[i] = T_cam_gcp
        grasp[i] = pose_to_pos_rpy(T_cam_gcp)
        object_pose[i] = T_cam_obj
    location = StoreLocation.parse(url)
    attrs = {
        "num_samples": n,
        "shard_size": shard_size,
        "camera": camera.to_dict(),
        "hand": "panda",
        "phi": np.eye(4).tolist(),
        "theta": 0.04,
        "omega": float(np.pi / 16),
        "seed": seed,
        "objects": [
            {"index": j, "id": name, "name": name, "source": "trimesh"} for j, (name, _) in enumerate(meshes)
        ],
        "generator": {"test": "tests/integration/test_train_support.py"},
    }
    create_store_arrays(location, attrs, camera.height, camera.width)
    for s in range(schema.num_shards_for(n, shard_size)):
        a, b = schema.shard_bounds(s, shard_size, n)
        write_shard(
            location,
            s,
            {
                schema.DEPTH: depth[a:b],
                schema.GRASP: grasp[a:b],
                schema.GRASP_POSE: grasp_pose[a:b],
                schema.OBJECT_INDEX: obj_of[a:b],
                schema.OBJECT_POSE: object_pose[a:b],
                schema.PENALTY: np.zeros(b - a, dtype=np.float32),
            },
        )
    finalize(location)
    return location.url
