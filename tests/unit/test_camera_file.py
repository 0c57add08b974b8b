"""Camera files (ROS CameraInfo / calibration YAML and JSON, RealSense JSON), intrinsics continuity, and
the Predictor protocol's hand check."""

from __future__ import annotations

import json

import numpy as np
import pytest
import trimesh

from shared.errors import InvalidInput
from shared.geometry.camera import CameraIntrinsics
from shared.geometry.pose import make_pose, rotation_angle_between
from shared.inference.camera_file import parse_camera_file
from shared.inference.options import GraspOptions
from shared.inference.pipeline import grasp_from_depth
from shared.inference.predictor import Predictor
from shared.policies.heuristic import HeuristicPredictor
from shared.rendering.pybullet_renderer import PyBulletRenderer

ROS_CALIBRATION = """
image_width: 640
image_height: 480
camera_name: depth
camera_matrix:
  rows: 3
  cols: 3
  data: [615.1, 0, 318.2, 0, 614.9, 241.7, 0, 0, 1]
distortion_model: plumb_bob
distortion_coefficients:
  rows: 1
  cols: 5
  data: [0, 0, 0, 0, 0]
"""

ROS1_MESSAGE = """
header:
  seq: 12
  frame_id: camera_depth_optical_frame
height: 480
width: 640
distortion_model: plumb_bob
D: [0.1, -0.2, 0.0, 0.0, 0.0]
K: [615.1, 0.0, 318.2, 0.0, 614.9, 241.7, 0.0, 0.0, 1.0]
R: [1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0]
P: [615.1, 0.0, 318.2, 0.0, 0.0, 614.9, 241.7, 0.0, 0.0, 0.0, 1.0, 0.0]
"""

ROS2_JSON = json.dumps({"height": 480, "width": 640, "distortion_model": "plumb_bob", "d": [],
                        "k": [615.1, 0, 318.2, 0, 614.9, 241.7, 0, 0, 1]})

REALSENSE = json.dumps({"depth": {"width": 640, "height": 480, "ppx": 318.2, "ppy": 241.7, "fx": 615.1,
                                  "fy": 614.9, "model": "Brown Conrady", "coeffs": [0, 0, 0, 0, 0]}})

EXPECTED = CameraIntrinsics(640, 480, 615.1, 614.9, 318.2, 241.7)


@pytest.mark.parametrize("text", [ROS_CALIBRATION, ROS1_MESSAGE, ROS2_JSON, REALSENSE],
                         ids=["ros-calibration", "ros1-message", "ros2-json", "realsense"])
def test_camera_files_parse(text):
    cam, warnings = parse_camera_file(text.encode())
    assert cam == EXPECTED
    assert bool(warnings) == (text is ROS1_MESSAGE)  # only that one has distortion


@pytest.mark.parametrize("text, needle", [
    (b"", "empty"), (b"\xff\xfe", "UTF-8"), (b"[1, 2", "neither YAML nor JSON"), (b"- 1\n- 2\n", "mapping"),
    (b"width: 640\nheight: 480\n", "not recognised"), (b"width: 640\nheight: 480\nK: [1, 2]\n", "9 finite"),
    (b"!!python/object/apply:os.system ['true']", "neither YAML nor JSON"),
])
def test_bad_camera_files_are_refused(text, needle):
    with pytest.raises(InvalidInput, match=needle):
        parse_camera_file(text)


def test_camera_file_must_fit_the_image():
    options = GraspOptions()
    with pytest.raises(InvalidInput, match="640 x 480"):
        options.intrinsics(320, 240, EXPECTED)
    with pytest.raises(InvalidInput, match="not both"):
        GraspOptions(fx=1.0).intrinsics(640, 480, EXPECTED)
    assert options.intrinsics(640, 480, EXPECTED) == EXPECTED


@pytest.fixture(scope="module")
def off_axis_view():
    """A box 6 degrees off the training camera's axis (the recentring then turns the virtual camera)."""
    T = make_pose(np.eye(3), [0.045, 0.0, 0.42])
    return PyBulletRenderer(CameraIntrinsics()).render(trimesh.creation.box(extents=(0.05, 0.08, 0.04)), T)


def test_result_is_continuous_in_the_intrinsics(off_axis_view):
    """fx = 241.4213562373095 is the training camera exactly; 241.42 is not: the same grasp either way."""
    poses = []
    for fx in (241.4213562373095, 241.42, 241.4):
        options = GraspOptions(fx=fx, fy=fx, cx=99.5, cy=99.5)
        poses.append(grasp_from_depth(off_axis_view, options, HeuristicPredictor()).T_cam_gcp)
    for T in poses[1:]:
        assert np.linalg.norm(T[:3, 3] - poses[0][:3, 3]) < 1e-3
        assert np.degrees(rotation_angle_between(T[:3, :3], poses[0][:3, :3])) < 0.5


def test_predictors_follow_the_protocol_and_a_foreign_hand_is_refused(off_axis_view):
    predictor = HeuristicPredictor(hand="panda")
    assert isinstance(predictor, Predictor)
    options = GraspOptions(fx=241.42, fy=241.42, cx=99.5, cy=99.5, hand="three_finger")
    with pytest.raises(InvalidInput, match="trained for the 'panda' hand"):
        grasp_from_depth(off_axis_view, options, predictor)
