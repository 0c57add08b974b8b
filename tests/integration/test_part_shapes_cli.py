"""`depthgrasp quality primitives --kinds`: generated cups, bowls, mugs and tools in the catalogue."""

from __future__ import annotations

import numpy as np
from typer.testing import CliRunner

from services.cli.main import build_app


def test_part_shapes_are_added_as_train_objects_and_unknown_kinds_exit_2(isolated_home, tmp_path):
    from shared.objects.catalogue import Catalogue

    runner = CliRunner()
    out = tmp_path / "parts"
    ok = runner.invoke(build_app(), ["quality", "primitives", "--count", "4", "--seed", "3", "--prefix", "pt",
                                     "--kinds", "cup,bowl,mug,tool", "--out", str(out)])
    assert ok.exit_code == 0, ok.output
    entries = Catalogue().select("usr-pt-*")
    assert sorted(e.name for e in entries) == ["pt-bowl-0001", "pt-cup-0000", "pt-mug-0002", "pt-tool-0003"]
    assert all(e.split == "train" for e in entries)
    bowl = Catalogue().load("usr-pt-bowl-0001")
    assert bowl.mesh.is_watertight and max(bowl.mesh.extents) > 0.08  # wider than the panda's opening
    np.testing.assert_allclose(bowl.mesh.bounds.mean(axis=0), 0.0, atol=1e-3)
    bad = runner.invoke(build_app(), ["quality", "primitives", "--count", "1", "--kinds", "cup,spoon",
                                      "--out", str(out)])
    assert bad.exit_code == 2 and "spoon" in bad.output


def _generated(tmp_path, count: int, prefix: str, kinds: str) -> list[tuple[str, np.ndarray]]:
    """``quality primitives`` through the CLI: each new entry's id and sorted extents (m), after checking
    that all are watertight train objects."""
    from shared.objects.catalogue import Catalogue

    args = ["quality", "primitives", "--count", str(count), "--seed", "5", "--prefix", prefix,
            "--kinds", kinds, "--out", str(tmp_path / prefix)]
    ok = CliRunner().invoke(build_app(), args)
    assert ok.exit_code == 0, ok.output
    entries = Catalogue().select(f"usr-{prefix}-*")
    assert len(entries) == count and all(e.split == "train" for e in entries)
    out = []
    for e in entries:
        mesh = Catalogue().load(e.id).mesh
        assert mesh.is_watertight
        out.append((e.id, np.sort(mesh.extents)))
    return out


def test_plates_are_thin_and_arcs_bent_watertight_train_objects(isolated_home, tmp_path):
    for object_id, extents in _generated(tmp_path, 6, "pl", "plate,arc"):
        if "-plate-" in object_id:
            assert 0.004 <= extents[0] <= 0.02 + 1e-9 and extents[1] >= 0.03
        else:  # a bent tube 24-40 mm thick, at least 80 mm long
            assert 0.024 <= extents[0] <= 0.04 + 1e-9 and extents[2] >= 0.08


def test_slabs_fit_the_jaws_across_their_thickness_only(isolated_home, tmp_path):
    for _, extents in _generated(tmp_path, 4, "sl", "slab"):
        assert 0.03 <= extents[0] <= 0.075 + 1e-9 and extents[1] >= 0.085 - 1e-9  # wider than the opening
