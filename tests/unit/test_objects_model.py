"""Mass properties and collision model of generated meshes against closed-form values."""

from __future__ import annotations

import numpy as np
import pytest
import trimesh
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from shared.geometry.pose import make_pose, random_rotation
from shared.objects.mesh_import import import_mesh
from shared.objects.model import mass_properties

dims = st.floats(min_value=0.01, max_value=0.3, allow_nan=False)
SETTINGS = settings(
    max_examples=15, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture]
)


def _write(mesh: trimesh.Trimesh, tmp_path, name: str) -> str:
    path = tmp_path / name
    mesh.export(path)
    return str(path)


@SETTINGS
@given(a=dims, b=dims, c=dims, seed=st.integers(0, 2**31 - 1), fmt=st.sampled_from(["obj", "stl", "ply"]))
def test_box_mass_properties_closed_form(tmp_path, a, b, c, seed, fmt):
    rng = np.random.default_rng(seed)
    R = random_rotation(rng)
    t = rng.uniform(-0.5, 0.5, 3)
    box = trimesh.creation.box(extents=(a, b, c), transform=make_pose(R, t))
    model = import_mesh(_write(box, tmp_path, f"box.{fmt}"))
    rel = 1e-5 if fmt == "obj" else 1e-4  # OBJ: 8 decimals; STL and binary PLY: float32
    volume = a * b * c
    assert model.watertight
    assert model.mass.volume == pytest.approx(volume, rel=rel)
    np.testing.assert_allclose(model.mass.center_of_mass, t, atol=1e-6)
    moments = volume / 12.0 * np.array([b * b + c * c, a * a + c * c, a * a + b * b])
    np.testing.assert_allclose(model.mass.principal_moments, np.sort(moments), rtol=10 * rel)
    assert model.mass.max_radius == pytest.approx(0.5 * np.sqrt(a * a + b * b + c * c), rel=rel)
    axes = model.mass.principal_axes
    np.testing.assert_allclose(axes.T @ axes, np.eye(3), atol=1e-9)
    assert np.linalg.det(axes) == pytest.approx(1.0)
    # the inertia tensor is frame-correct: R diag(I_box) R^T
    atol = 10 * rel * moments.max()
    np.testing.assert_allclose(model.mass.inertia(), R @ np.diag(moments) @ R.T, rtol=10 * rel, atol=atol)
    # sorted moments with distinct values -> each axis is a box axis (up to sign)
    order = np.argsort(moments)
    if np.min(np.diff(np.sort(moments))) > 1e-3 * moments.max():
        for k, i in enumerate(order):
            assert abs(abs(axes[:, k] @ R[:, i]) - 1.0) < 1e-6


@SETTINGS
@given(r=dims)
def test_sphere_mass_properties(tmp_path, r):
    sphere = trimesh.creation.icosphere(subdivisions=4, radius=r)
    model = import_mesh(_write(sphere, tmp_path, "sphere.ply"))
    volume = 4.0 / 3.0 * np.pi * r**3
    assert model.watertight
    assert model.mass.volume == pytest.approx(volume, rel=5e-3)  # inscribed polyhedron
    np.testing.assert_allclose(model.mass.center_of_mass, 0.0, atol=1e-9 + 1e-6 * r)
    np.testing.assert_allclose(model.mass.principal_moments, 0.4 * volume * r * r, rtol=1e-2)
    assert model.mass.max_radius == pytest.approx(r, rel=1e-6)


@SETTINGS
@given(r=dims, h=dims)
def test_cylinder_mass_properties(tmp_path, r, h):
    cylinder = trimesh.creation.cylinder(radius=r, height=h, sections=128)
    model = import_mesh(_write(cylinder, tmp_path, "cyl.stl"))
    volume = np.pi * r * r * h
    assert model.mass.volume == pytest.approx(volume, rel=2e-3)
    i_axis = 0.5 * volume * r * r
    i_side = volume * (3 * r * r + h * h) / 12.0
    np.testing.assert_allclose(model.mass.principal_moments, np.sort([i_side, i_side, i_axis]), rtol=5e-3)
    assert model.mass.max_radius == pytest.approx(np.hypot(r, h / 2), rel=1e-6)
    # the symmetric axis is z
    k = int(np.argmin(np.abs(model.mass.principal_moments - i_axis)))
    assert abs(model.mass.principal_axes[2, k]) == pytest.approx(1.0, abs=1e-6)


def test_mass_properties_not_recentred():
    box = trimesh.creation.box(extents=(0.1, 0.2, 0.3))
    box.apply_translation([1.0, 2.0, 3.0])
    props = mass_properties(box)
    np.testing.assert_allclose(props.center_of_mass, [1.0, 2.0, 3.0], atol=1e-12)
    assert props.to_dict()["volume"] == pytest.approx(0.006)
    again = type(props).from_dict(props.to_dict())
    np.testing.assert_allclose(again.principal_axes, props.principal_axes)
    assert props.inertia(mass=2.0)[0, 0] == pytest.approx(2.0 * (0.2**2 + 0.3**2) / 12)


def test_fcl_geometry_cached_and_collision_object_placed(tmp_path):
    import fcl

    model = import_mesh(_write(trimesh.creation.box(extents=(0.1, 0.1, 0.1)), tmp_path, "cube.obj"))
    assert model.fcl_geometry() is model.fcl_geometry()
    probe = fcl.CollisionObject(fcl.Box(0.02, 0.02, 0.02), fcl.Transform(np.eye(3), np.zeros(3)))
    probe_far = fcl.CollisionObject(fcl.Box(0.02, 0.02, 0.02), fcl.Transform(np.eye(3), [0.3, 0, 0.0]))

    def hit(a, b):
        return fcl.collide(a, b, fcl.CollisionRequest(), fcl.CollisionResult()) > 0

    # the probe touches the surface when the box is shifted by 0.05 along x
    assert hit(model.collision_object(make_pose(np.eye(3), [0.05, 0, 0])), probe)
    assert not hit(model.collision_object(), probe_far)
    assert hit(model.collision_object(make_pose(np.eye(3), [0.3, 0.0, 0.045])), probe_far)
    with pytest.raises(ValueError):
        model.collision_object(np.eye(3))


@settings(max_examples=20, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(scale=st.floats(min_value=1e-3, max_value=1e3).map(lambda x: float(np.float32(x))))
def test_scale_units_check_and_scaling_laws(tmp_path, scale):
    from shared.errors import MeshError

    path = tmp_path / "unit_box.ply"
    trimesh.creation.box(extents=(0.1, 0.05, 0.02)).export(path)
    largest = 0.1 * scale
    if not 0.005 <= largest <= 2.0:
        with pytest.raises(MeshError, match="--scale"):
            import_mesh(path, scale=scale)
        return
    model = import_mesh(path, scale=scale)
    assert model.extents.max() == pytest.approx(largest, rel=1e-6)
    assert model.mass.volume == pytest.approx(1e-4 * scale**3, rel=1e-5)
    assert model.mass.max_radius == pytest.approx(0.5 * np.sqrt(0.1**2 + 0.05**2 + 0.02**2) * scale, rel=1e-6)
    largest_moment = 1e-4 * (0.1**2 + 0.05**2) / 12 * scale**5  # density 1: m^5 scaling
    assert model.mass.principal_moments[-1] == pytest.approx(largest_moment, rel=1e-5)
