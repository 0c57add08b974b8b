"""Type aliases and protocols for the values passed around the pipeline (in the style of trimesh's ``typed``).

Only for annotations: importing this module costs nothing at run time (numpy and ``typing`` only; the
concrete classes it names are imported for type checkers alone, so any module may import it without
creating an import cycle).

Arrays carry their dtype, not their shape; give the shape, unit and frame in the docstring as usual::

    from shared.typed import ArrayF, HandLike, ObjectLike

    def evaluate(obj: ObjectLike, hand: HandLike, T_obj_gcp: ArrayF) -> bool:
        '''``T_obj_gcp`` (4, 4) float, metres: the GCP in the object frame.'''

The protocols list what the domain code uses of each value, so a test double or another implementation
type-checks without subclassing; annotate with the concrete class (``shared.hands.hand.Hand``,
``shared.objects.model.ObjectModel``, ``shared.store.reader.SampleStore``) where a function needs more.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import TYPE_CHECKING, Any, Protocol, TypeAlias, runtime_checkable

import numpy as np
from numpy.typing import ArrayLike, NDArray

from shared.progress import Progress  # the progress callback: ``progress(done, total, **info)``

if TYPE_CHECKING:
    import trimesh

    from shared.geometry.camera import CameraIntrinsics
    from shared.hands.hand import Finger, Pad
    from shared.hands.kinematics import Chain
    from shared.objects.model import MassProperties

__all__ = [
    "ArrayLike", "ArrayF", "ArrayF32", "ArrayI", "ArrayB", "Pose", "Poses", "Points", "Depth",
    "Integer", "Floating", "NDArray",
    "ObjectLike", "HandLike", "PredictorLike", "RendererLike", "StoreLike", "FclObject", "Progress",
]

# ---------------------------------------------------------------- arrays
#: float64 array of any shape
ArrayF: TypeAlias = NDArray[np.float64]
#: float32 array of any shape (depth images, network inputs)
ArrayF32: TypeAlias = NDArray[np.float32]
#: integer array of any shape (indices, faces)
ArrayI: TypeAlias = NDArray[np.integer[Any]]
#: boolean array of any shape (masks)
ArrayB: TypeAlias = NDArray[np.bool_]
#: a rigid transform (4, 4) float, metres (``T_a_b``, see ``shared.geometry.pose``)
Pose: TypeAlias = NDArray[np.float64]
#: a stack of rigid transforms (n, 4, 4) float, metres
Poses: TypeAlias = NDArray[np.float64]
#: points or vectors (n, 3) float, metres (or unit vectors)
Points: TypeAlias = NDArray[np.float64]
#: a depth image (H, W) float32, metres, 0 = invalid
Depth: TypeAlias = NDArray[np.float32]
#: an integer, Python or numpy
Integer: TypeAlias = int | np.integer[Any]
#: a real number, Python or numpy
Floating: TypeAlias = float | np.floating[Any]

#: an ``fcl.CollisionObject`` (fcl ships no type information)
FclObject: TypeAlias = Any


# ---------------------------------------------------------------- protocols
@runtime_checkable
class ObjectLike(Protocol):
    """A graspable object (``shared.objects.model.ObjectModel``): mesh in the object frame, metres."""

    @property
    def id(self) -> str: ...

    @property
    def name(self) -> str: ...

    @property
    def mesh(self) -> trimesh.Trimesh: ...

    @property
    def mass(self) -> MassProperties: ...

    def fcl_geometry(self) -> Any:
        """The mesh as an ``fcl.BVHModel`` (object frame)."""
        ...

    def collision_object(self, T: ArrayF | None = None) -> FclObject:
        """A new ``fcl.CollisionObject`` placed at ``T`` (4, 4), ``T_world_obj``."""
        ...


@runtime_checkable
class HandLike(Protocol):
    """An end-effector (``shared.hands.hand.Hand``); every pose is ``T_world_gcp`` (4, 4), metres."""

    @property
    def name(self) -> str: ...

    @property
    def num_fingers(self) -> int: ...

    @property
    def fingers(self) -> list[Finger]: ...

    @property
    def joint_names(self) -> list[str]: ...

    @property
    def closing_joints(self) -> list[str]: ...

    @property
    def contact_links(self) -> list[str]: ...

    @property
    def max_aperture(self) -> float: ...

    @property
    def chain(self) -> Chain:
        """The kinematic tree (joints with parent and child links)."""
        ...

    def config_at(self, t: Any, preshape: dict[str, float] | None = None) -> ArrayF: ...

    def open_config(self, preshape: dict[str, float] | None = None) -> ArrayF: ...

    def closed_config(self, preshape: dict[str, float] | None = None) -> ArrayF: ...

    def link_poses(self, T_world_gcp: ArrayF, q: Any = None) -> dict[str, ArrayF]: ...

    def collision_objects(self, T_world_gcp: ArrayF, q: Any = None,
                          links: Any = None) -> list[tuple[str, object]]: ...

    def collides(self, obj: FclObject, T_world_gcp: ArrayF, q: Any = None, links: Any = None) -> bool: ...

    def colliding_links(self, obj: FclObject, T_world_gcp: ArrayF, q: Any = None, links: Any = None,
                        first: bool = False) -> list[str]: ...

    def collides_with_points(self, points: ArrayF, radius: float, T_world_gcp: ArrayF, q: Any = None,
                             links: Any = None) -> bool: ...

    def pads(self, q: Any = None, T_world_gcp: ArrayF | None = None) -> list[Pad]: ...

    def link_meshes(self) -> dict[str, trimesh.Trimesh]: ...

    def mesh(self, T_world_gcp: ArrayF | None = None, q: Any = None) -> trimesh.Trimesh: ...


@runtime_checkable
class PredictorLike(Protocol):
    """A grasp model (``shared.inference.predictor.Predictor``): depth (H, W) f32 m -> (6,) pos + rpy."""

    model_id: str
    camera: CameraIntrinsics
    hand: Any

    def predict(self, depth: NDArray[Any]) -> NDArray[Any]: ...


@runtime_checkable
class RendererLike(Protocol):
    """A depth renderer (``shared.rendering.base.Renderer``): metric depth (H, W) f32 m, 0 = no surface."""

    camera: CameraIntrinsics

    def render(self, obj: Any, T_cam_obj: ArrayF, T_cam_table: ArrayF | None = None) -> NDArray[Any]: ...


@runtime_checkable
class StoreLike(Protocol):
    """A readable sample store (``shared.store.reader.SampleStore``)."""

    url: str

    @property
    def attrs(self) -> dict[str, Any]: ...

    @property
    def num_samples(self) -> int: ...

    @property
    def shard_size(self) -> int: ...

    @property
    def num_shards(self) -> int: ...

    @property
    def objects(self) -> list[dict[str, Any]]: ...

    def completed_shards(self) -> list[int]: ...

    def read_shard(self, shard_index: int, names: tuple[str, ...] | None = None,
                   raw_depth: bool = False) -> dict[str, Any]: ...

    def read(self, indices: Sequence[int] | NDArray[Any], names: tuple[str, ...] | None = None,
             raw_depth: bool = False) -> dict[str, Any]: ...


if TYPE_CHECKING:  # the concrete classes satisfy the protocols (checked by mypy, never run)
    from shared.hands.hand import Hand
    from shared.objects.model import ObjectModel
    from shared.store.reader import SampleStore

    def _conforms(obj: ObjectModel, hand: Hand, store: SampleStore) -> tuple[ObjectLike, HandLike, StoreLike]:
        return obj, hand, store
