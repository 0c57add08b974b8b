"""Issue 12: mesh import caps (file size, face count) refuse a huge mesh before it is parsed, in < 1 s."""

from __future__ import annotations

import os
import time

import pytest
import trimesh

from shared.errors import MeshError
from shared.objects.catalogue import Catalogue
from shared.objects.mesh_import import import_mesh
from shared.objects.mesh_limits import MeshLimits, check_mesh_file

GIB = 1 << 30


def _sparse_ply(path, faces: int, size: int) -> None:
    header = (f"ply\nformat binary_little_endian 1.0\nelement vertex {3 * faces}\nproperty float x\n"
              f"property float y\nproperty float z\nelement face {faces}\n"
              "property list uchar int vertex_indices\nend_header\n").encode()
    with open(path, "wb") as fh:
        fh.write(header)
    os.truncate(path, size)  # a hole: no disk used


@pytest.mark.parametrize("suffix", [".ply", ".obj", ".stl"])
def test_a_1_gib_sparse_mesh_is_refused_in_under_a_second(tmp_path, suffix):
    path = tmp_path / f"huge{suffix}"
    if suffix == ".ply":
        _sparse_ply(path, 50_000_000, GIB)
    else:
        path.write_bytes(b"v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 3\n" if suffix == ".obj" else b"solid x\n")
        os.truncate(path, GIB)
    t0 = time.perf_counter()
    with pytest.raises(MeshError, match="1,024.0 MiB, more than the mesh import limit of 128.0 MiB"):
        import_mesh(path)
    with pytest.raises(MeshError, match="mesh import limit"):
        Catalogue().add(path, name="huge")
    assert time.perf_counter() - t0 < 1.0
    assert Catalogue().user_entries() == []


def test_face_caps_from_headers_and_streamed_counts(tmp_path, monkeypatch):
    sphere = trimesh.creation.icosphere(subdivisions=3, radius=0.05)  # 1,280 faces
    files = {}
    for suffix, kw in ((".ply", {}), (".stl", {}), (".obj", {})):
        files[suffix] = tmp_path / f"sphere{suffix}"
        sphere.export(files[suffix], **kw)
    ascii_stl = tmp_path / "ascii.stl"
    ascii_stl.write_bytes(trimesh.exchange.stl.export_stl_ascii(sphere).encode())
    files["ascii"] = ascii_stl
    for path in files.values():
        assert check_mesh_file(path) == 1280, path
    monkeypatch.setenv("DEPTHGRASP_MESH_MAX_FACES", "1000")
    assert MeshLimits().max_faces == 1000
    for path in files.values():
        with pytest.raises(MeshError, match="1,280 faces, more than the mesh import limit of 1,000"):
            import_mesh(path)
    trimesh.creation.box(extents=(0.05, 0.05, 0.05)).export(tmp_path / "box.stl")
    assert import_mesh(tmp_path / "box.stl").report["faces_read"] == 12  # under the cap
    monkeypatch.setenv("DEPTHGRASP_MESH_MAX_BYTES", "1000")
    with pytest.raises(MeshError, match="DEPTHGRASP_MESH_MAX_BYTES"):
        import_mesh(files[".ply"])


def test_a_ply_declaring_huge_or_no_faces_is_refused_from_its_header(tmp_path):
    big = tmp_path / "claims.ply"
    _sparse_ply(big, 40_000_000, 4096)  # a small file whose header claims 40 M faces
    with pytest.raises(MeshError, match="40,000,000 faces"):
        import_mesh(big)
    empty = tmp_path / "points.ply"
    _sparse_ply(empty, 0, 4096)
    with pytest.raises(MeshError, match="declares no face"):
        import_mesh(empty)


def test_a_urdf_mesh_above_the_cap_is_refused(tmp_path):
    _sparse_ply(tmp_path / "part.ply", 50_000_000, GIB)
    urdf = tmp_path / "obj.urdf"
    urdf.write_text('<robot name="o"><link name="l"><collision><geometry><mesh filename="part.ply"/>'
                    "</geometry></collision></link></robot>")
    with pytest.raises(MeshError, match="part.ply is 1,024.0 MiB"):
        import_mesh(urdf)
