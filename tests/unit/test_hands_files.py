"""Hand description files: round trips, a user-written hand, and clear errors for bad files."""

from __future__ import annotations

import textwrap

import numpy as np
import pytest
import trimesh
import yaml

from shared.errors import InvalidInput, NotFound
from shared.hands import list_hands, load_hand, parse_hand_yaml
from shared.hands.registry import DATA_DIR
from tests.unit.fcl_support import mesh_object

USER_HAND = textwrap.dedent(
    """
    name: my_gripper
    description: two boxes on a plate, one finger from an STL next to this file
    root: base
    links:
      - name: base
        collision:
          - {type: box, size: [0.1, 0.02, 0.02], origin: {xyz: [0, 0, -0.01]}}
      - name: jaw_a
        collision:
          - {type: mesh, path: jaw.stl}
      - name: jaw_b
        collision:
          - {type: box, size: [0.01, 0.02, 0.05], origin: {xyz: [0, 0, 0.025]}}
    joints:
      - {name: a, type: prismatic, parent: base, child: jaw_a, origin: {xyz: [-0.005, 0, 0]},
         axis: [-1, 0, 0], limits: [0.0, 0.03]}
      - {name: b, type: prismatic, parent: base, child: jaw_b, origin: {xyz: [0.005, 0, 0]},
         axis: [1, 0, 0], limits: [0.0, 0.03], mimic: {joint: a}}
    gcp:
      link: base
      origin: {xyz: [0, 0, 0.035]}
    fingers:
      - {name: a, joints: [a], rates: [1], open: [0.03], closed: [0.0],
         links: [jaw_a], contact_links: [jaw_a]}
    pads:
      - {link: jaw_a, center: [0.005, 0, 0.025], normal: [1, 0, 0], u_axis: [0, 1, 0], size: [0.02, 0.05]}
    """
)


def _write_user_hand(folder):
    trimesh.creation.box(
        extents=(0.01, 0.02, 0.05), transform=trimesh.transformations.translation_matrix([0, 0, 0.025])
    ).export(folder / "jaw.stl")
    path = folder / "my_gripper.yaml"
    path.write_text(USER_HAND)
    return path


@pytest.mark.parametrize("name", ["panda", "three_finger"])
def test_builtin_hand_files_round_trip(name, tmp_path):
    hand = load_hand(name)
    text = hand.description.to_yaml()
    again = parse_hand_yaml(text)
    assert again == hand.description
    # written next to nothing else: pybullet_data:// paths keep working from any folder
    path = tmp_path / f"{name}_copy.yaml"
    path.write_text(text)
    copy = load_hand(path)
    q = hand.config_at(0.4)
    for link, T in hand.link_poses_gcp(q).items():
        np.testing.assert_allclose(copy.link_poses_gcp(q)[link], T)
    assert copy.summary()["num_closing_joints"] == hand.summary()["num_closing_joints"]


def test_user_written_hand_loads_and_works(tmp_path, isolated_home):
    path = _write_user_hand(tmp_path)
    hand = load_hand(path)
    assert hand.name == "my_gripper" and hand.num_fingers == 1
    assert hand.joint_names == ["a"]  # b mimics a
    assert hand.max_aperture == pytest.approx(0.0)  # one pad only: no pair
    poses = hand.link_poses_gcp(hand.open_config())
    np.testing.assert_allclose(poses["jaw_a"][:3, 3], [-0.035, 0, -0.035])
    np.testing.assert_allclose(poses["jaw_b"][:3, 3], [0.035, 0, -0.035])  # mimic joint follows
    # a 5 cm wide block between the jaws (6 cm apart): free when open, squeezed when closed
    obj = mesh_object(trimesh.creation.box(extents=(0.05, 0.01, 0.01)))
    assert not hand.collides(obj, np.eye(4))
    assert hand.colliding_links(obj, np.eye(4), hand.closed_config()) == ["jaw_a", "jaw_b"]
    # dropped into HOME/hands it is listed and loadable by name
    (isolated_home / "hands").mkdir(exist_ok=True)
    (isolated_home / "hands" / "my_gripper.yaml").write_text(USER_HAND)
    (isolated_home / "hands" / "jaw.stl").write_bytes((tmp_path / "jaw.stl").read_bytes())
    assert "my_gripper" in list_hands()
    assert load_hand("my_gripper").name == "my_gripper"


def _broken(**changes) -> str:
    data = yaml.safe_load((DATA_DIR / "panda.yaml").read_text())
    for key, value in changes.items():
        data[key] = value(data) if callable(value) else value
    return yaml.safe_dump(data)


def _without(key):
    def drop(data):
        del data[key]
        return data

    return drop


@pytest.mark.parametrize(
    "text, fragment",
    [
        ("name: [unclosed", "not valid YAML"),
        ("- just\n- a list\n", "must hold a mapping"),
        (_broken(root="nowhere"), "root link 'nowhere'"),
        (_broken(gcp=_without("gcp")), "gcp"),
        (
            _broken(joints=lambda d: d["joints"] + [dict(d["joints"][0], name="dup")]),
            "child of only one joint",
        ),
        (
            _broken(joints=lambda d: [dict(d["joints"][0], limits=[0.04, 0.0]), d["joints"][1]]),
            "lower <= upper",
        ),
        (_broken(joints=lambda d: [dict(d["joints"][0], type="ball"), d["joints"][1]]), "type"),
        (
            _broken(fingers=lambda d: [dict(d["fingers"][0], open=[0.5]), d["fingers"][1]]),
            "outside its limits",
        ),
        (_broken(fingers=lambda d: [dict(d["fingers"][0], rates=[1, 2]), d["fingers"][1]]), "rates needs 1"),
        (_broken(fingers=lambda d: [d["fingers"][0], d["fingers"][0]]), "close only one finger"),
        (_broken(links=lambda d: d["links"] + [{"name": "floating"}]), "not connected to the root"),
        (
            _broken(
                links=lambda d: (
                    [{"name": "panda_hand", "collision": [{"type": "box", "size": [0, 1, 1]}]}]
                    + d["links"][1:]
                )
            ),
            "positive",
        ),
        (_broken(pads=lambda d: [dict(d["pads"][0], link="panda_hand")]), "contact links"),
        (_broken(extra_key=1), "extra"),
    ],
)
def test_bad_hand_files_give_clear_errors(tmp_path, text, fragment):
    path = tmp_path / "bad.yaml"
    path.write_text(text)
    with pytest.raises(InvalidInput) as info:
        load_hand(path)
    assert fragment in str(info.value)
    assert str(path) in str(info.value)


def test_missing_mesh_and_unreadable_mesh(tmp_path):
    path = tmp_path / "hand.yaml"
    path.write_text(USER_HAND)  # jaw.stl not written
    with pytest.raises(NotFound, match="jaw.stl"):
        load_hand(path)
    (tmp_path / "jaw.stl").write_text("this is not an STL file\n")
    hand_text = USER_HAND.replace("my_gripper", "other")
    (tmp_path / "other.yaml").write_text(hand_text)
    with pytest.raises(InvalidInput, match="jaw.stl"):
        load_hand(tmp_path / "other.yaml").link_meshes()
