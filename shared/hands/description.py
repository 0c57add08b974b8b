"""Hand description files: the YAML schema a user writes to describe a hand.

A hand file holds (all lengths in metres, angles in radians)::

    name: my_gripper
    description: free text
    root: palm                      # root link; the hand's base frame
    links:
      - name: palm
        collision:                  # one or more shapes, each with an optional origin in the link frame
          - {type: box, size: [0.08, 0.02, 0.04], origin: {xyz: [0, 0, 0.02]}}
          - {type: mesh, path: pybullet_data://franka_panda/meshes/collision/hand.obj}
      - name: finger_a
        collision: [{type: capsule, radius: 0.008, length: 0.05}]
    joints:
      - name: slide_a
        type: prismatic             # revolute | prismatic | fixed
        parent: palm
        child: finger_a
        origin: {xyz: [0, 0, 0.05], rpy: [0, 0, 0]}   # T_parent_joint at q = 0
        axis: [0, 1, 0]            # in the joint frame
        limits: [0.0, 0.04]
        mimic: {joint: other, multiplier: 1.0, offset: 0.0}   # optional: q = multiplier * q_other + offset
    gcp:                            # grasp centre point frame, Z = approach direction
      link: palm
      origin: {xyz: [0, 0, 0.1]}
    fingers:                        # the closing motion
      - name: a
        joints: [slide_a]           # closing joints, base to tip
        rates: [1.0]                # coupled velocity ratios
        open: [0.04]                # joint values of the open hand
        closed: [0.0]               # joint values of the closed hand
        links: [finger_a]           # links of the finger, base to tip
        contact_links: [finger_a]   # links that may touch the object
    preshape: {spread: 0.0}         # default of actuated joints that do not close (fixed during a grasp)
    pads:                           # optional contact pads (planar rectangles) on contact links
      - {link: finger_a, center: [0, 0, 0.04], normal: [0, -1, 0], u_axis: [1, 0, 0], size: [0.02, 0.02]}

Shapes: ``box`` (``size`` full extents), ``sphere`` (``radius``), ``cylinder`` (``radius``,
``length``, axis = shape Z, centred), ``capsule`` (``radius``, ``length`` between the two sphere
centres, axis = shape Z, centred), ``mesh`` (``path``, optional ``scale``). A mesh path is either
``pybullet_data://relative/path`` (resolved against ``pybullet_data.getDataPath()``), an absolute path,
or a path relative to the YAML file's folder.
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Annotated, Literal

import yaml
from pydantic import BaseModel, ConfigDict, Field, ValidationError, field_validator, model_validator

from shared.errors import InvalidInput, NotFound, invalid_input

PYBULLET_DATA_SCHEME = "pybullet_data://"

Vec3 = tuple[float, float, float]


class _Frozen(BaseModel):
    model_config = ConfigDict(frozen=True, extra="forbid")


class Origin(_Frozen):
    """A rigid offset: translation ``xyz`` metres and extrinsic X-Y-Z ``rpy`` radians."""

    xyz: Vec3 = (0.0, 0.0, 0.0)
    rpy: Vec3 = (0.0, 0.0, 0.0)

    @field_validator("xyz", "rpy")
    @classmethod
    def _finite(cls, v: Vec3) -> Vec3:
        if not all(math.isfinite(x) for x in v):
            raise ValueError("must be finite numbers")
        return v


def _positive(v: float) -> float:
    if not (math.isfinite(v) and v > 0):
        raise ValueError(f"must be a positive number, got {v}")
    return v


def _positive_vec(v: Vec3) -> Vec3:
    for x in v:
        _positive(x)
    return v


class BoxShape(_Frozen):
    type: Literal["box"] = "box"
    size: Vec3
    origin: Origin = Origin()

    @field_validator("size")
    @classmethod
    def _pos(cls, v: Vec3) -> Vec3:
        return _positive_vec(v)


class SphereShape(_Frozen):
    type: Literal["sphere"] = "sphere"
    radius: float
    origin: Origin = Origin()

    @field_validator("radius")
    @classmethod
    def _pos(cls, v: float) -> float:
        return _positive(v)


class _RadiusLength(_Frozen):
    """A shape of a ``radius`` and a ``length`` (m) along its z axis: the cylinder and the capsule."""

    type: str
    radius: float
    length: float
    origin: Origin = Origin()

    @field_validator("radius", "length")
    @classmethod
    def _pos(cls, v: float) -> float:
        return _positive(v)


class CylinderShape(_RadiusLength):
    type: Literal["cylinder"] = "cylinder"


class CapsuleShape(_RadiusLength):
    type: Literal["capsule"] = "capsule"


class MeshShape(_Frozen):
    type: Literal["mesh"] = "mesh"
    path: str
    scale: Vec3 = (1.0, 1.0, 1.0)
    origin: Origin = Origin()

    @field_validator("scale")
    @classmethod
    def _pos(cls, v: Vec3) -> Vec3:
        return _positive_vec(v)


Shape = Annotated[
    BoxShape | SphereShape | CylinderShape | CapsuleShape | MeshShape, Field(discriminator="type")
]


class LinkSpec(_Frozen):
    name: str
    collision: tuple[Shape, ...] = ()


class Mimic(_Frozen):
    joint: str
    multiplier: float = 1.0
    offset: float = 0.0


class JointSpec(_Frozen):
    name: str
    type: Literal["revolute", "prismatic", "fixed"]
    parent: str
    child: str
    origin: Origin = Origin()
    axis: Vec3 = (0.0, 0.0, 1.0)
    limits: tuple[float, float] = (0.0, 0.0)
    mimic: Mimic | None = None

    @model_validator(mode="after")
    def _check(self) -> JointSpec:
        if self.type != "fixed":
            if math.sqrt(sum(a * a for a in self.axis)) < 1e-9:
                raise ValueError(f"joint {self.name!r}: axis must be non-zero")
            lo, hi = self.limits
            if not (math.isfinite(lo) and math.isfinite(hi) and lo <= hi):
                raise ValueError(f"joint {self.name!r}: limits must be finite with lower <= upper")
        return self


class GcpSpec(_Frozen):
    link: str
    origin: Origin = Origin()


class FingerSpec(_Frozen):
    name: str
    joints: tuple[str, ...]
    rates: tuple[float, ...]
    open: tuple[float, ...]
    closed: tuple[float, ...]
    links: tuple[str, ...]
    contact_links: tuple[str, ...]

    @model_validator(mode="after")
    def _check(self) -> FingerSpec:
        n = len(self.joints)
        if n == 0:
            raise ValueError(f"finger {self.name!r} needs at least one closing joint")
        for key in ("rates", "open", "closed"):
            if len(getattr(self, key)) != n:
                raise ValueError(f"finger {self.name!r}: {key} needs {n} values (one per joint)")
        if any(not (math.isfinite(r) and r > 0) for r in self.rates):
            raise ValueError(f"finger {self.name!r}: rates must be positive")
        if not set(self.contact_links) <= set(self.links):
            raise ValueError(f"finger {self.name!r}: contact_links must be among its links")
        return self


class PadSpec(_Frozen):
    """A planar rectangular contact pad on ``link``: centre, inward normal, width axis (link frame)."""

    link: str
    center: Vec3
    normal: Vec3
    u_axis: Vec3
    size: tuple[float, float]


class HandDescription(_Frozen):
    """Validated content of a hand file (see the module docstring)."""

    name: str
    description: str = ""
    root: str
    links: tuple[LinkSpec, ...]
    joints: tuple[JointSpec, ...] = ()
    gcp: GcpSpec
    fingers: tuple[FingerSpec, ...]
    preshape: dict[str, float] = Field(default_factory=dict)
    pads: tuple[PadSpec, ...] = ()

    @model_validator(mode="after")
    def _check_tree(self) -> HandDescription:
        links = [link.name for link in self.links]
        joints = {j.name: j for j in self.joints}
        _check_links_and_joints(self, links, joints)
        _check_connected(self, set(links))
        if self.gcp.link not in links:
            raise ValueError(f"gcp link {self.gcp.link!r} is not among the links")
        closing = _check_fingers(self, set(links), joints)
        _check_preshape(self, joints, closing)
        contact = {c for f in self.fingers for c in f.contact_links}
        for pad in self.pads:
            if pad.link not in contact:
                raise ValueError(f"pad on {pad.link!r}: pads must lie on contact links")
        return self

    def to_yaml(self) -> str:
        """Serialise to YAML text that :func:`parse_hand_yaml` reads back to an equal description."""
        data = self.model_dump(mode="json")
        return yaml.safe_dump(data, sort_keys=False, default_flow_style=None)


def _actuated(joint: JointSpec | None) -> bool:
    """A joint that moves on its own: present, not fixed, not mimicking another."""
    return joint is not None and joint.type != "fixed" and joint.mimic is None


def _check_links_and_joints(d: HandDescription, links: list[str], joints: dict[str, JointSpec]) -> None:
    """Unique link and joint names, the root among the links, each link the child of one joint at most,
    joints between known links (never into the root), mimics of actuated joints."""
    if len(set(links)) != len(links):
        raise ValueError("link names must be unique")
    if d.root not in links:
        raise ValueError(f"root link {d.root!r} is not among the links")
    if len(joints) != len(d.joints):
        raise ValueError("joint names must be unique")
    children = [j.child for j in d.joints]
    if len(set(children)) != len(children):
        raise ValueError("a link can be the child of only one joint")
    for j in d.joints:
        for end in (j.parent, j.child):
            if end not in links:
                raise ValueError(f"joint {j.name!r} refers to unknown link {end!r}")
        if j.child == d.root:
            raise ValueError(f"joint {j.name!r}: the root link cannot be a child")
        if j.mimic is not None and not _actuated(joints.get(j.mimic.joint)):
            raise ValueError(f"joint {j.name!r} mimics {j.mimic.joint!r}, which is not an actuated joint")


def _check_connected(d: HandDescription, links: set[str]) -> None:
    """Every link reachable from the root (no cycles, no orphans)."""
    reached, frontier = {d.root}, [d.root]
    while frontier:
        parent = frontier.pop()
        for j in d.joints:
            if j.parent == parent and j.child not in reached:
                reached.add(j.child)
                frontier.append(j.child)
    if reached != links:
        raise ValueError(f"links not connected to the root: {sorted(links - reached)}")


def _check_fingers(d: HandDescription, links: set[str], joints: dict[str, JointSpec]) -> list[str]:
    """At least one finger, uniquely named, each closing actuated joints of its own within their limits and
    naming known links. Returns the closing joints."""
    if not d.fingers:
        raise ValueError("a hand needs at least one finger")
    closing: list[str] = []
    for f in d.fingers:
        for name in f.joints:
            if not _actuated(joints.get(name)):
                raise ValueError(f"finger {f.name!r}: closing joint {name!r} must be an actuated joint")
            closing.append(name)
        for value, kind in ((f.open, "open"), (f.closed, "closed")):
            for name, q in zip(f.joints, value, strict=True):
                lo, hi = joints[name].limits
                if not (lo - 1e-9 <= q <= hi + 1e-9):
                    raise ValueError(f"finger {f.name!r}: {kind} value {q} of {name!r} outside its limits")
        for link in f.links:
            if link not in links:
                raise ValueError(f"finger {f.name!r} refers to unknown link {link!r}")
    if len(set(closing)) != len(closing):
        raise ValueError("a joint can close only one finger")
    if len({f.name for f in d.fingers}) != len(d.fingers):
        raise ValueError("finger names must be unique")
    return closing


def _check_preshape(d: HandDescription, joints: dict[str, JointSpec], closing: list[str]) -> None:
    """Preshape joints: actuated, closing no finger, values within their limits."""
    for name, value in d.preshape.items():
        j = joints.get(name)
        if j is None or not _actuated(j) or name in closing:
            raise ValueError(f"preshape joint {name!r} must be an actuated joint that does not close")
        if not (j.limits[0] - 1e-9 <= value <= j.limits[1] + 1e-9):
            raise ValueError(f"preshape value {value} of {name!r} outside its limits")


def parse_hand_yaml(text: str, source: str = "<string>") -> HandDescription:
    """Parse and validate hand YAML ``text``; ``InvalidInput`` with the reason on any problem."""
    try:
        data = yaml.safe_load(text)
    except yaml.YAMLError as exc:
        raise InvalidInput(f"hand file {source} is not valid YAML: {exc}") from None
    if not isinstance(data, dict):
        raise InvalidInput(
            f"hand file {source} must hold a mapping (name, root, links, joints, gcp, fingers)"
        )
    try:
        return HandDescription.model_validate(data)
    except ValidationError as exc:
        raise invalid_input(exc, f"hand file {source} is invalid: ", limit=5, where="<top>") from None


def read_hand_file(path: str | Path) -> HandDescription:
    """Read and validate the hand file at ``path`` (``NotFound`` if missing)."""
    path = Path(path)
    if not path.is_file():
        raise NotFound(f"hand file {path} does not exist")
    try:
        text = path.read_text()
    except (OSError, UnicodeDecodeError) as exc:
        raise InvalidInput(f"cannot read hand file {path}: {exc}") from None
    return parse_hand_yaml(text, source=str(path))


def resolve_mesh_path(path: str, base_dir: Path | None) -> Path:
    """Resolve a hand-file mesh ``path``: ``pybullet_data://``, absolute, or relative to ``base_dir``."""
    if path.startswith(PYBULLET_DATA_SCHEME):
        import pybullet_data

        resolved = Path(pybullet_data.getDataPath()) / path[len(PYBULLET_DATA_SCHEME) :]
    else:
        resolved = Path(path).expanduser()
        if not resolved.is_absolute():
            resolved = (base_dir or Path.cwd()) / resolved
    if not resolved.is_file():
        raise NotFound(f"hand mesh {path!r} not found (looked at {resolved})")
    return resolved
