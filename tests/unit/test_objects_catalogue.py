"""The catalogue: built-ins, selection specs, cached loading, atomic user adds."""

from __future__ import annotations

import json

import numpy as np
import pytest
import trimesh
from pydantic import ValidationError

from shared.errors import InvalidInput, MeshError, NotFound
from shared.objects.builtin import BROKEN_RANDOM_URDFS, NAMED_OBJECTS
from shared.objects.catalogue import Catalogue, ObjectEntry


@pytest.fixture
def catalogue(isolated_home):
    return Catalogue(isolated_home)


def _box_file(path, extents=(0.08, 0.05, 0.03)):
    trimesh.creation.box(extents=extents).export(path)
    return path


def test_builtin_training_objects(catalogue):
    entries = catalogue.entries()
    train = catalogue.select("train")
    assert len(train) >= 1000
    ids = [e.id for e in entries]
    assert len(set(ids)) == len(ids) and len({e.name for e in entries}) == len(entries)
    assert ids[:3] == ["rnd-000", "rnd-001", "rnd-002"] and "rnd-999" in ids
    assert not {f"rnd-{i:03d}" for i in BROKEN_RANDOM_URDFS} & set(ids)  # unusable sources left out
    assert {oid for oid, *_ in NAMED_OBJECTS} <= set(ids)
    assert all(e.source == "pybullet_data" and e.split == "train" for e in train)
    assert not any("ycb" in str(e.path).lower() for e in entries)
    assert all(e.path.is_file() for e in entries)


def test_select_specs(catalogue):
    assert [e.id for e in catalogue.select("rnd-01*")] == [f"rnd-{i:03d}" for i in range(10, 20)]
    assert [e.id for e in catalogue.select("duck")] == ["pb-duck"]  # by name
    assert [e.id for e in catalogue.select("pb-duck")] == ["pb-duck"]  # by id
    assert [e.id for e in catalogue.select("rnd-001, duck,toy_*,rnd-001")] == [
        "rnd-001", "pb-duck", "pb-toy-cube", "pb-toy-cylinder", "pb-toy-prism"
    ]
    assert len(catalogue.select("all")) == len(catalogue.entries())
    long_list = ",".join(f"rnd-{i:03d}" for i in range(100))  # longer than a file name may be
    assert len(catalogue.select(long_list)) == 100
    with pytest.raises(NotFound, match="closest: duck"):
        catalogue.select("duk")
    with pytest.raises(NotFound, match="rnd-555"):
        catalogue.get("rnd-5555")
    with pytest.raises(NotFound):
        catalogue.select("nothing-like-this*")
    with pytest.raises(InvalidInput):
        catalogue.select("  ")


def test_folder_selection_is_adhoc_test_split(catalogue, tmp_path):
    folder = tmp_path / "mine"
    folder.mkdir()
    _box_file(folder / "a.obj")
    _box_file(folder / "a_collision_vhacd.stl")  # collision proxy of a: skipped
    _box_file(folder / "b.stl")
    (folder / "notes.txt").write_text("not a mesh")
    selected = catalogue.select(str(folder))
    expected = [("mine-a", "test", "folder"), ("mine-b", "test", "folder")]
    assert [(e.id, e.split, e.source) for e in selected] == expected
    assert catalogue.user_entries() == []  # not added
    model = catalogue.load(selected[1])
    assert model.id == "mine-b" and model.split == "test" and model.watertight
    assert catalogue.select(str(folder / "b.stl"))[0].id == "mine-b"


def test_load_cached_and_invalidated(catalogue, tmp_path):
    folder = tmp_path / "objs"
    folder.mkdir()
    path = _box_file(folder / "box.obj")
    entry = catalogue.select(str(folder))[0]
    first = catalogue.load(entry)
    second = catalogue.load(entry)
    assert (first.report["cache"], second.report["cache"]) == ("miss", "hit")
    np.testing.assert_array_equal(first.mesh.vertices, second.mesh.vertices)
    np.testing.assert_array_equal(first.mesh.faces, second.mesh.faces)
    np.testing.assert_allclose(first.mass.principal_moments, second.mass.principal_moments)
    assert second.watertight and second.mass.volume == pytest.approx(0.08 * 0.05 * 0.03)
    _box_file(path, extents=(0.1, 0.05, 0.03))  # the source changes -> miss, new data
    third = catalogue.load(entry)
    assert third.report["cache"] == "miss" and third.extents[0] == pytest.approx(0.1)
    scaled = catalogue.load(entry.model_copy(update={"scale": 0.5}))  # the scale changes -> miss
    assert scaled.report["cache"] == "miss" and scaled.extents[0] == pytest.approx(0.05)
    assert catalogue.load(entry).report["cache"] == "miss"  # only the newest key is kept per id


def test_builtin_load_hand_sized_and_cached(catalogue):
    rng = np.random.default_rng(7)
    ids = [f"rnd-{i:03d}" for i in rng.choice(1000, size=3, replace=False)] + ["pb-duck", "pb-lego", "pb-mug"]
    for oid in ids:
        model = catalogue.load(oid)
        assert model.watertight, oid
        assert 0.05 <= model.extents.max() <= 0.19, (oid, model.extents)
        assert model.mass.volume > 0 and model.mass.max_radius > 0
        assert catalogue.load(oid).report["cache"] == "hit"


def test_add_then_list_and_show(catalogue, tmp_path):
    src = _box_file(tmp_path / "my box.stl")
    entry = catalogue.add(src, split="mine")
    assert entry.id == "usr-my_box" and entry.name == "my_box" and entry.source == "user"
    assert entry.path.parent == catalogue.mesh_dir and entry.path.is_file()
    src.unlink()  # the catalogue keeps its own copy
    assert catalogue.select("mine") == [entry]
    assert catalogue.get("my_box") == entry
    model = catalogue.load(entry)
    assert model.report["cache"] == "hit" and model.watertight  # primed by add
    assert model.mass.volume == pytest.approx(0.08 * 0.05 * 0.03)
    reopened = Catalogue(catalogue.home)
    assert reopened.user_entries() == [entry]
    record = json.loads(catalogue.file.read_text())["objects"][0]
    assert record["mesh"] == "meshes/usr-my_box.ply"  # relative to HOME/catalogue
    mm = _box_file(tmp_path / "mm.obj", extents=(80.0, 50.0, 30.0))
    entry_mm = catalogue.add(mm, name="box_mm", scale=0.001)
    assert catalogue.load(entry_mm).extents.max() == pytest.approx(0.08)
    assert catalogue.remove("box_mm").id == "usr-box_mm"
    assert [e.id for e in catalogue.user_entries()] == ["usr-my_box"]
    with pytest.raises(InvalidInput, match="built-in"):
        catalogue.remove("pb-duck")


def test_failed_add_adds_nothing(catalogue, tmp_path):
    good = catalogue.add(_box_file(tmp_path / "good.obj"))
    before = catalogue.file.read_bytes()
    meshes_before = sorted(p.name for p in catalogue.mesh_dir.iterdir())
    (tmp_path / "empty.obj").write_bytes(b"")
    (tmp_path / "junk.stl").write_text("solid nothing\nendsolid\n")
    bad = [tmp_path / "empty.obj", tmp_path / "junk.stl", _box_file(tmp_path / "mm.ply", (80.0, 50.0, 30.0))]
    for path in bad:
        with pytest.raises(MeshError):
            catalogue.add(path)
    with pytest.raises(InvalidInput, match="already exists"):
        catalogue.add(_box_file(tmp_path / "good2.obj"), name="good")
    with pytest.raises(InvalidInput, match="already exists"):
        catalogue.add(_box_file(tmp_path / "duck.obj"))  # a built-in name
    with pytest.raises(InvalidInput, match="invalid split"):
        catalogue.add(_box_file(tmp_path / "other.obj"), split="bad split!")
    assert catalogue.file.read_bytes() == before
    assert sorted(p.name for p in catalogue.mesh_dir.iterdir()) == meshes_before
    assert catalogue.user_entries() == [good]


def test_damaged_catalogue_file_is_a_clear_error(catalogue):
    catalogue.dir.mkdir(parents=True, exist_ok=True)
    catalogue.file.write_text("{not json")
    with pytest.raises(InvalidInput, match="damaged"):
        catalogue.entries()


def test_entry_is_frozen():
    entry = ObjectEntry(id="x", name="x", source="user", split="user", path="x.obj", scale=1.0)
    with pytest.raises(ValidationError):
        entry.id = "y"
    with pytest.raises(ValidationError):
        ObjectEntry(id="x", name="x", source="user", split="user", path="x.obj", scale=0.0)


@pytest.mark.slow
def test_every_ycb_mesh_adds_watertight(catalogue, ycb_dir):
    scans = sorted(ycb_dir.glob("*.obj"))
    proxies = sorted(ycb_dir.glob("*.stl"))  # V-HACD collision meshes: STL soups of convex pieces
    assert len(scans) >= 20
    for path in scans + proxies:
        entry = catalogue.add(path, split="ycb")
        model = catalogue.load(entry)
        assert model.watertight, path.name
        assert model.mass.volume > 0 and 0.005 < model.extents.max() < 0.5
        if path.suffix == ".obj":
            assert model.report["faces"] >= 10000
    assert len(catalogue.select("ycb")) == len(scans) + len(proxies)
    assert not any(e.split == "train" for e in catalogue.select("ycb"))
    folder = catalogue.select(str(ycb_dir))  # the scans only, the proxies are skipped
    assert [e.name for e in folder] == [p.stem for p in scans] and all(e.split == "test" for e in folder)
