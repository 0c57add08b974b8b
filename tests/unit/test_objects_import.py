"""The import pipeline: cleaning, units check, bad files, URDFs, random_urdfs bodies."""

from __future__ import annotations

import numpy as np
import pytest
import trimesh

from shared.errors import MeshError
from shared.objects.builtin import pybullet_data_dir
from shared.objects.mesh_import import import_mesh


def _box(extents=(0.1, 0.06, 0.04), offset=(0.0, 0.0, 0.0)) -> trimesh.Trimesh:
    box = trimesh.creation.box(extents=extents)
    box.apply_translation(offset)
    return box


def test_stl_soup_vertices_merged(tmp_path):
    path = tmp_path / "box.stl"
    _box().export(path)  # STL stores 3 vertices per triangle
    model = import_mesh(path)
    assert len(model.mesh.vertices) == 8 and len(model.mesh.faces) == 12
    assert model.report["vertices_merged"] == 36 - 8
    assert model.watertight


def test_tiny_fragment_removed_degenerate_and_duplicate_faces_dropped(tmp_path):
    box = _box()
    speck = trimesh.creation.box(extents=(0.0005, 0.0005, 0.0005))  # 0.5 % of the box size
    speck.apply_translation([0.3, 0.0, 0.0])
    v = np.vstack([box.vertices, speck.vertices, [[0.0, 0.0, 0.0], [0.01, 0.0, 0.0], [0.02, 0.0, 0.0]]])
    nb, ns = len(box.vertices), len(speck.vertices)
    sliver = [[nb + ns, nb + ns + 1, nb + ns + 2]]  # collinear points: zero area
    f = np.vstack([box.faces, box.faces[:2], speck.faces + nb, sliver, [[0, 0, 1]]])
    path = tmp_path / "dirty.ply"
    trimesh.Trimesh(v, f, process=False).export(path)
    model = import_mesh(path)
    assert model.report["fragments_removed"] >= 1
    assert model.report["degenerate_faces_removed"] >= 1
    assert model.report["duplicate_faces_removed"] == 2
    assert len(model.mesh.faces) == 12
    assert model.mesh.bounds[1, 0] == pytest.approx(0.05)  # the speck at x = 0.3 is gone
    assert model.mass.volume == pytest.approx(0.1 * 0.06 * 0.04)


def test_inverted_winding_fixed(tmp_path):
    box = _box()
    path = tmp_path / "inside_out.obj"
    trimesh.Trimesh(box.vertices, box.faces[:, ::-1], process=False).export(path)
    model = import_mesh(path)
    assert model.watertight and model.mass.volume == pytest.approx(0.1 * 0.06 * 0.04)
    # outward normals: the normal of each face points away from the centre
    centres = model.mesh.triangles_center - model.mass.center_of_mass
    assert np.all(np.einsum("ij,ij->i", centres, model.mesh.face_normals) > 0)


def test_hole_filled(tmp_path):
    box = _box()
    path = tmp_path / "open.obj"
    trimesh.Trimesh(box.vertices, box.faces[1:], process=False).export(path)  # one triangle missing
    model = import_mesh(path)
    assert model.watertight
    assert model.report["bodies_with_holes_filled"] == 1
    assert model.mass.volume == pytest.approx(0.1 * 0.06 * 0.04)


def test_overlapping_bodies_unioned(tmp_path):
    a = _box((0.1, 0.04, 0.04))
    b = _box((0.04, 0.1, 0.04))  # a cross: overlap 0.04^3
    path = tmp_path / "cross.obj"
    trimesh.util.concatenate([a, b]).export(path)
    model = import_mesh(path)
    assert model.report["bodies_unioned"] == 2
    assert model.watertight
    expected = 2 * 0.1 * 0.04 * 0.04 - 0.04**3
    assert model.mass.volume == pytest.approx(expected, rel=1e-6)
    assert model.mesh.contains([[0.0, 0.0, 0.0], [0.045, 0.0, 0.0]]).all()
    assert not model.mesh.contains([[0.045, 0.045, 0.0]]).any()


def test_open_mesh_without_repair_keeps_hull_mass(tmp_path):
    # an open cylinder (no caps): a tube cannot be closed by fan filling of a small hole
    tube = trimesh.creation.annulus(r_min=0.039, r_max=0.04, height=0.1)
    keep = np.abs(tube.face_normals[:, 2]) < 0.5  # drop the annulus caps, keep both walls
    walls = trimesh.Trimesh(tube.vertices, tube.faces[keep], process=False)
    outer = walls.split(only_watertight=False)
    outer = max(outer, key=lambda m: m.area)
    path = tmp_path / "tube.ply"
    outer.export(path)
    model = import_mesh(path)
    assert not model.watertight  # two large open ends: trimesh does not fill them
    assert model.report["mass_from"] == "convex_hull"
    assert model.mass.volume == pytest.approx(np.pi * 0.04**2 * 0.1, rel=0.02)
    assert model.mass.max_radius == pytest.approx(np.hypot(0.04, 0.05), rel=1e-3)


def test_millimetre_mesh_rejected_with_scale_hint(tmp_path):
    path = tmp_path / "mm.stl"
    _box((100.0, 60.0, 40.0)).export(path)
    with pytest.raises(MeshError, match=r"millimetres.*--scale 0\.001"):
        import_mesh(path)
    model = import_mesh(path, scale=0.001)
    assert model.extents.max() == pytest.approx(0.1)


def test_tiny_mesh_rejected_with_scale_hint(tmp_path):
    path = tmp_path / "tiny.obj"
    _box((0.003, 0.002, 0.001)).export(path)
    with pytest.raises(MeshError, match=r"less than 5 mm.*--scale 10"):
        import_mesh(path)


def test_bad_files_rejected(tmp_path):
    (tmp_path / "empty.obj").write_bytes(b"")
    (tmp_path / "text.obj").write_text("this is not a mesh\n")
    (tmp_path / "text.stl").write_text("hello\n")
    (tmp_path / "noise.ply").write_bytes(np.random.default_rng(0).bytes(2048))
    (tmp_path / "mesh.xyz").write_text("1 2 3\n")
    (tmp_path / "bad.urdf").write_text("<robot><link")
    cases = {
        "empty.obj": "empty",
        "text.obj": "no triangles",
        "text.stl": "text.stl",
        "noise.ply": "noise.ply",
        "mesh.xyz": "unsupported format",
        "missing.obj": "does not exist",
        "bad.urdf": "not valid URDF",
    }
    for name, fragment in cases.items():
        with pytest.raises(MeshError, match=fragment):
            import_mesh(tmp_path / name)
    with pytest.raises(MeshError, match="scale"):
        import_mesh(tmp_path / "text.obj", scale=-1.0)


def test_flat_surface_has_no_volume(tmp_path):
    path = tmp_path / "plane.obj"
    v = np.array([[0, 0, 0], [0.1, 0, 0], [0.1, 0.1, 0], [0, 0.1, 0]], dtype=float)
    trimesh.Trimesh(v, [[0, 1, 2], [0, 2, 3]], process=False).export(path)
    with pytest.raises(MeshError, match="no volume"):
        import_mesh(path)


def _col(geometry: str) -> str:
    return f"<collision><geometry>{geometry}</geometry></collision>"


def _write_urdf(tmp_path, body: str, name="obj.urdf"):
    path = tmp_path / name
    path.write_text(f'<robot name="t"><link name="base">{body}</link></robot>')
    return path


def test_urdf_collision_mesh_scale_and_origin(tmp_path):
    _box((10.0, 6.0, 4.0)).export(tmp_path / "col.obj")
    _box((20.0, 20.0, 20.0)).export(tmp_path / "vis.obj")
    path = _write_urdf(
        tmp_path,
        '<visual><geometry><mesh filename="vis.obj" scale="0.01 0.01 0.01"/></geometry></visual>'
        '<collision><origin xyz="0.1 0 0" rpy="0 0 1.5707963267948966"/>'
        '<geometry><mesh filename="col.obj" scale="0.01"/></geometry></collision>',
    )
    model = import_mesh(path)
    np.testing.assert_allclose(model.extents, [0.06, 0.1, 0.04], atol=1e-9)  # rotated 90 deg about z
    np.testing.assert_allclose(model.mass.center_of_mass, [0.1, 0.0, 0.0], atol=1e-9)
    assert model.report["urdf_geometry"] == ["collision:mesh"]


def test_urdf_visual_fallback_and_primitives(tmp_path):
    _box((0.1, 0.1, 0.1)).export(tmp_path / "vis.stl")
    model = import_mesh(
        _write_urdf(
            tmp_path,
            '<visual><geometry><mesh filename="vis.stl"/></geometry></visual>'
            '<collision><geometry><sphere radius="0.05"/></geometry></collision>',
        )
    )
    assert model.report["urdf_geometry"] == ["visual:mesh"]  # a mesh beats a primitive
    model = import_mesh(_write_urdf(tmp_path, _col('<box size="0.1 0.05 0.02"/>')))
    assert model.mass.volume == pytest.approx(1e-4)
    model = import_mesh(_write_urdf(tmp_path, _col('<cylinder radius="0.02" length="0.1"/>')))
    assert model.mass.volume == pytest.approx(np.pi * 0.02**2 * 0.1, rel=0.01)


def test_urdf_errors(tmp_path):
    with pytest.raises(MeshError, match="not found"):
        import_mesh(_write_urdf(tmp_path, _col('<mesh filename="nope.obj"/>')))
    with pytest.raises(MeshError, match="no <collision> or <visual>"):
        import_mesh(_write_urdf(tmp_path, ""))
    two = tmp_path / "arm.urdf"
    box = '<collision><geometry><box size="0.1 0.1 0.1"/></geometry></collision>'
    two.write_text(f'<robot name="a"><link name="l1">{box}</link><link name="l2">{box}</link></robot>')
    with pytest.raises(MeshError, match="articulated"):
        import_mesh(two)


def test_random_urdf_bodies_unioned_not_stripped():
    path = pybullet_data_dir() / "random_urdfs" / "000" / "000.urdf"
    if not path.is_file():
        pytest.skip("pybullet_data random_urdfs missing")
    model = import_mesh(path)
    assert model.watertight
    assert model.report["bodies"] >= 3 and model.report["bodies_unioned"] == model.report["bodies"]
    assert model.report["fragments_removed"] == 0
    assert 0.09 <= model.extents.max() <= 0.18  # the URDF scale 0.015 applied
    raw = trimesh.load(path.with_suffix(".obj"), force="mesh")
    raw.apply_scale(0.015)
    assert model.mass.volume <= sum(b.volume for b in raw.split()) + 1e-12


def test_stl_soup_of_touching_and_overlapping_bodies(tmp_path):
    # three closed boxes in one STL triangle soup: a and b share a face, c overlaps b and shares
    # an edge line with it, so vertex merging creates edges with 4 faces
    a = _box((0.04, 0.04, 0.04))
    b = _box((0.04, 0.04, 0.04), offset=(0.04, 0.0, 0.0))
    c = _box((0.04, 0.04, 0.04), offset=(0.06, 0.0, 0.0))
    path = tmp_path / "soup.stl"
    trimesh.util.concatenate([a, b, c]).export(path)
    model = import_mesh(path)
    assert model.report["bodies"] == 3 and model.report["bodies_unioned"] == 3
    assert model.watertight
    assert model.mass.volume == pytest.approx(0.04 * 0.04 * 0.10, rel=1e-5)
    np.testing.assert_allclose(model.extents, [0.12 - 0.02, 0.04, 0.04], atol=1e-6)


def test_nonfinite_vertices_dropped(tmp_path):
    box = _box()
    v = np.vstack([box.vertices, [[np.nan, 0.0, 0.0]]])
    f = np.vstack([box.faces, [[0, 1, len(v) - 1]]])
    path = tmp_path / "nan.obj"
    lines = [f"v {x} {y} {z}" for x, y, z in v] + [f"f {i + 1} {j + 1} {k + 1}" for i, j, k in f]
    path.write_text("\n".join(lines) + "\n")
    model = import_mesh(path)
    assert model.report["nonfinite_faces_removed"] == 1 and model.watertight
    path.write_text("v nan nan nan\nv nan 0 0\nv 0 nan 0\nf 1 2 3\n")
    with pytest.raises(MeshError, match="non-finite"):
        import_mesh(path)


def test_hollow_solid_keeps_its_cavity(tmp_path):
    outer = _box((0.1, 0.1, 0.1))
    inner = _box((0.05, 0.05, 0.05))
    inner.invert()  # an inward-facing inner shell: a closed cavity
    path = tmp_path / "hollow.ply"
    trimesh.util.concatenate([outer, inner]).export(path)
    model = import_mesh(path)
    assert model.report["cavities"] == 1 and model.watertight
    assert model.mass.volume == pytest.approx(0.1**3 - 0.05**3)
    assert not model.mesh.contains([[0.0, 0.0, 0.0]])[0] and model.mesh.contains([[0.04, 0.0, 0.0]])[0]


def test_reimport_of_a_cleaned_mesh_is_stable(tmp_path):
    from shared.objects.mesh_import import write_ply

    a = _box((0.1, 0.04, 0.04))
    b = _box((0.04, 0.1, 0.04))
    soup = tmp_path / "cross.stl"
    trimesh.util.concatenate([a, b]).export(soup)
    sources = [soup, pybullet_data_dir() / "random_urdfs" / "000" / "000.urdf"]
    for source in sources:
        first = import_mesh(source)
        write_ply(first.mesh, tmp_path / "stored.ply")
        again = import_mesh(tmp_path / "stored.ply")
        assert again.watertight and again.report["vertices_merged"] == 0
        assert again.mass.volume == pytest.approx(first.mass.volume, rel=1e-9)
        np.testing.assert_allclose(again.mass.center_of_mass, first.mass.center_of_mass, atol=1e-12)
