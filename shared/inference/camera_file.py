"""Camera files: the intrinsics of an upload from a ROS ``CameraInfo`` or a RealSense intrinsics JSON.

:func:`parse_camera_file` accepts, as YAML or JSON text (JSON is YAML):

* a ROS calibration file (``camera_calibration`` / ``camera_info_manager``): ``image_width``,
  ``image_height``, ``camera_matrix: {rows: 3, cols: 3, data: [9 numbers]}``, optional
  ``distortion_coefficients``;
* a ROS ``sensor_msgs/CameraInfo`` message (``rostopic echo``, ``ros2 topic echo``, or its JSON):
  ``width``, ``height``, ``K`` (ROS 1) or ``k`` (ROS 2), optional ``D`` / ``d``;
* a RealSense intrinsics JSON (``rs2_intrinsics``: ``width``, ``height``, ``fx``, ``fy``, ``ppx``,
  ``ppy``, ``model``, ``coeffs``), flat or nested one level deep (``{"depth": {...}}``,
  ``{"intrinsics": {...}}``).

Returns the :class:`CameraIntrinsics` (pixels) and warnings (non-zero distortion is ignored: depth
images are expected rectified, as RealSense and ``depth_image_proc`` give them). Only plain data is
read (``yaml.safe_load``, at most ``MAX_CAMERA_FILE_BYTES``); a file that is none of the above is an
:class:`shared.errors.InvalidInput` that says which keys were expected.
"""

from __future__ import annotations

import numpy as np

from shared.errors import InvalidInput
from shared.geometry.camera import CameraIntrinsics

MAX_CAMERA_FILE_BYTES = 64 * 1024
_EXPECTED = ("a ROS CameraInfo (width, height, K) or calibration file (image_width, image_height, "
             "camera_matrix), or a RealSense intrinsics JSON (width, height, fx, fy, ppx, ppy)")


def _number(d: dict, key: str) -> float:
    try:
        value = float(d[key])
    except (TypeError, ValueError):
        raise InvalidInput(f"camera file: {key} must be a number, got {d[key]!r}") from None
    if not np.isfinite(value):
        raise InvalidInput(f"camera file: {key} must be finite")
    return value


def _size(d: dict, wkey: str, hkey: str) -> tuple[int, int]:
    w, h = _number(d, wkey), _number(d, hkey)
    if w != int(w) or h != int(h) or w <= 0 or h <= 0:
        raise InvalidInput(f"camera file: image size must be positive whole pixels, got {w} x {h}")
    return int(w), int(h)


def _matrix(value, name: str) -> np.ndarray:
    if isinstance(value, dict):
        value = value.get("data")
    try:
        arr = np.asarray(value, dtype=float).ravel()
    except (TypeError, ValueError):
        raise InvalidInput(f"camera file: {name} must be 9 numbers") from None
    if arr.size != 9 or not np.isfinite(arr).all():
        raise InvalidInput(f"camera file: {name} must be 9 finite numbers (row-major 3 x 3), got {arr.size}")
    return arr.reshape(3, 3)


def _distortion(value) -> list[str]:
    if isinstance(value, dict):
        value = value.get("data")
    try:
        coeffs = np.asarray(value if value is not None else [], dtype=float).ravel()
    except (TypeError, ValueError):
        return ["camera file: distortion coefficients unreadable, ignored"]
    if coeffs.size and np.nanmax(np.abs(coeffs)) > 1e-9:
        return ["the camera file has non-zero distortion coefficients; they are ignored (upload a rectified "
                "depth image)"]
    return []


def _from_dict(d: dict) -> tuple[CameraIntrinsics, list[str]]:
    if "camera_matrix" in d and "image_width" in d:
        w, h = _size(d, "image_width", "image_height")
        return _from_K(w, h, _matrix(d["camera_matrix"], "camera_matrix")), _distortion(
            d.get("distortion_coefficients"))
    for kkey, dkey in (("K", "D"), ("k", "d")):
        if kkey in d and "width" in d:
            w, h = _size(d, "width", "height")
            return _from_K(w, h, _matrix(d[kkey], kkey)), _distortion(d.get(dkey))
    if {"fx", "fy", "ppx", "ppy", "width", "height"} <= set(d):
        w, h = _size(d, "width", "height")
        cam = CameraIntrinsics(w, h, _number(d, "fx"), _number(d, "fy"), _number(d, "ppx"), _number(d, "ppy"))
        return cam, _distortion(d.get("coeffs"))
    raise InvalidInput(f"camera file not recognised (keys: {', '.join(sorted(map(str, d))[:12])}): "
                       f"expected {_EXPECTED}")


def _from_K(w: int, h: int, K: np.ndarray) -> CameraIntrinsics:
    if abs(K[0, 1]) > 1e-9 or np.abs(K[2] - [0, 0, 1]).max() > 1e-9 or abs(K[1, 0]) > 1e-9:
        raise InvalidInput(f"camera file: K must be [[fx, 0, cx], [0, fy, cy], [0, 0, 1]], got {K.tolist()}")
    return CameraIntrinsics(w, h, float(K[0, 0]), float(K[1, 1]), float(K[0, 2]), float(K[1, 2]))


def parse_camera_file(data: bytes | str) -> tuple[CameraIntrinsics, list[str]]:
    """Camera file bytes or text (module doc) -> ``(intrinsics, warnings)``; InvalidInput when unreadable."""
    import yaml

    if isinstance(data, bytes):
        if len(data) > MAX_CAMERA_FILE_BYTES:
            raise InvalidInput(f"camera file is {len(data)} bytes, more than {MAX_CAMERA_FILE_BYTES}")
        try:
            data = data.decode("utf-8")
        except UnicodeDecodeError:
            raise InvalidInput(f"camera file is not UTF-8 text: expected {_EXPECTED}") from None
    if not data.strip():
        raise InvalidInput(f"camera file is empty: expected {_EXPECTED}")
    try:
        doc = yaml.safe_load(data.replace("\t", "  "))
    except yaml.YAMLError as exc:
        raise InvalidInput(f"camera file is neither YAML nor JSON: {str(exc).splitlines()[0]}") from None
    except RecursionError:  # PyYAML's composer recurses once per nesting level
        raise InvalidInput(f"camera file nests too deeply: expected {_EXPECTED}") from None
    if not isinstance(doc, dict):
        raise InvalidInput(f"camera file must hold a mapping: expected {_EXPECTED}")
    try:
        return _from_dict(doc)
    except InvalidInput:
        nested = [v for v in doc.values() if isinstance(v, dict)]
        for sub in nested:
            try:
                return _from_dict(sub)
            except InvalidInput:
                continue
        raise
