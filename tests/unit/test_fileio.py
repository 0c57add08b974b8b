"""shared.fileio: the one atomic-write helper."""

from __future__ import annotations

import numpy as np
import pytest

from shared.fileio import atomic_path, atomic_write_bytes, atomic_write_text, temporary_sibling


def test_write_replaces_whole_file_and_leaves_no_temporary(tmp_path):
    target = tmp_path / "record.json"
    target.write_text("old")
    atomic_write_text(target, "new")
    assert target.read_text() == "new"
    atomic_write_bytes(target, b"\x00\x01", fsync=True)
    assert target.read_bytes() == b"\x00\x01"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["record.json"]


def test_failed_write_keeps_old_file_and_removes_temporary(tmp_path):
    target = tmp_path / "data.npz"
    target.write_bytes(b"old")
    with pytest.raises(RuntimeError, match="writer failed"):
        with atomic_path(target) as tmp:
            tmp.write_bytes(b"partial")
            raise RuntimeError("writer failed")
    assert target.read_bytes() == b"old"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["data.npz"]


def test_atomic_path_takes_a_handle_writer(tmp_path):
    target = tmp_path / "arrays.npz"
    with atomic_path(target) as tmp, open(tmp, "wb") as handle:
        np.savez(handle, a=np.arange(3))
    assert np.array_equal(np.load(target)["a"], np.arange(3))
    assert [p.name for p in tmp_path.iterdir()] == ["arrays.npz"]


def test_temporary_names_are_hidden_unique_siblings(tmp_path):
    a, b = temporary_sibling(tmp_path / "model.pt"), temporary_sibling(tmp_path / "model.pt")
    assert a != b and a.parent == tmp_path
    assert a.name.startswith(".model.pt.") and a.name.endswith(".tmp")
