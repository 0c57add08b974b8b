"""Forward kinematics of a hand's kinematic tree.

Joint ``j`` with parent link ``P`` and child link ``C`` gives ``T_P_C(q) = T_P_joint @ M_j(q)`` where
``T_P_joint`` is the joint's ``origin`` and ``M_j`` rotates by ``q`` radians about the joint ``axis``
(revolute) or translates by ``q`` metres along it (prismatic); fixed joints have ``M = I``.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from shared.hands.description import HandDescription, JointSpec


def axis_rotation(axis: np.ndarray, angle: float) -> np.ndarray:
    """(3, 3) rotation by ``angle`` radians about unit ``axis`` (3,) (Rodrigues)."""
    x, y, z = axis
    c, s = np.cos(angle), np.sin(angle)
    C = 1.0 - c
    return np.array(
        [
            [c + x * x * C, x * y * C - z * s, x * z * C + y * s],
            [y * x * C + z * s, c + y * y * C, y * z * C - x * s],
            [z * x * C - y * s, z * y * C + x * s, c + z * z * C],
        ]
    )


@dataclass(frozen=True)
class Chain:
    """Topologically ordered joints of a hand with index maps.

    ``joint_names`` are the actuated joints (not fixed, not mimic): the entries of a configuration
    vector ``q`` (n_joints,). ``links`` are in tree order, root first.
    """

    root: str
    links: tuple[str, ...]
    joints: tuple[JointSpec, ...]
    joint_names: tuple[str, ...]
    origins: tuple[np.ndarray, ...]
    axes: tuple[np.ndarray, ...]
    source: tuple[tuple[int, float, float], ...]  # per joint: (index in q or -1, multiplier, offset)
    lower: np.ndarray
    upper: np.ndarray

    @classmethod
    def from_description(cls, desc: HandDescription) -> Chain:
        from shared.hands.geometry import origin_to_pose

        ordered: list[JointSpec] = []
        links = [desc.root]

        def visit(parent: str) -> None:  # depth first, in file order: joints grouped by finger
            for j in desc.joints:
                if j.parent == parent:
                    ordered.append(j)
                    links.append(j.child)
                    visit(j.child)

        visit(desc.root)
        actuated = [j.name for j in ordered if j.type != "fixed" and j.mimic is None]
        index = {name: i for i, name in enumerate(actuated)}
        source = []
        for j in ordered:
            if j.type == "fixed":
                source.append((-1, 0.0, 0.0))
            elif j.mimic is not None:
                source.append((index[j.mimic.joint], j.mimic.multiplier, j.mimic.offset))
            else:
                source.append((index[j.name], 1.0, 0.0))
        by_name = {j.name: j for j in ordered}
        axes = tuple(np.asarray(j.axis, dtype=float) / np.linalg.norm(j.axis) for j in ordered)
        return cls(
            root=desc.root,
            links=tuple(links),
            joints=tuple(ordered),
            joint_names=tuple(actuated),
            origins=tuple(origin_to_pose(j.origin) for j in ordered),
            axes=axes,
            source=tuple(source),
            lower=np.array([by_name[n].limits[0] for n in actuated], dtype=float),
            upper=np.array([by_name[n].limits[1] for n in actuated], dtype=float),
        )

    def joint_values(self, q: np.ndarray) -> np.ndarray:
        """Value (len(joints),) of every joint in tree order (mimic joints resolved, fixed = 0)."""
        values = np.zeros(len(self.joints))
        for k, (i, mult, off) in enumerate(self.source):
            if i >= 0:
                values[k] = mult * q[i] + off
        return values

    def link_transforms(self, q: np.ndarray) -> dict[str, np.ndarray]:
        """``T_root_link`` (4, 4) of every link for configuration ``q`` (n_joints,)."""
        poses = {self.root: np.eye(4)}
        values = self.joint_values(q)
        for joint, origin, axis, value in zip(self.joints, self.origins, self.axes, values, strict=True):
            T = poses[joint.parent] @ origin
            if joint.type == "revolute":
                M = np.eye(4)
                M[:3, :3] = axis_rotation(axis, value)
                T = T @ M
            elif joint.type == "prismatic":
                T = T.copy()
                T[:3, 3] += T[:3, :3] @ (axis * value)
            poses[joint.child] = T
        return poses
