"""The callers of the one rigid-transform check (``shared.geometry.pose``): phi, store verification, table."""

import numpy as np
import pytest

from shared.errors import InvalidInput
from shared.generation.spec import DatasetSpec
from shared.store.verify import _rigid_problems

REFLECTION = np.diag([1.0, 1.0, -1.0, 1.0])


def test_phi_must_be_a_rigid_4x4():
    base = {"objects": "a", "samples_per_object": 4, "shard_size": 4}
    assert DatasetSpec(**base, phi=np.eye(4).tolist()).phi_matrix().shape == (4, 4)
    with pytest.raises(InvalidInput, match="phi must be a finite 4 x 4"):
        DatasetSpec(**base, phi=np.eye(4)[:3].tolist() + [[0.0, 0.0, 0.0, np.nan]])
    with pytest.raises(InvalidInput, match="phi must be a rigid transform"):
        DatasetSpec(**base, phi=REFLECTION.tolist())
    row = np.eye(4)
    row[3, 0] = 1e-3
    with pytest.raises(InvalidInput, match="phi must be a rigid transform"):
        DatasetSpec(**base, phi=row.tolist())


def test_store_verification_is_strict_and_names_at_most_five_samples():
    T = np.tile(np.eye(4), (9, 1, 1))
    T[1, :3, :3] *= 1 + 2e-4  # R^T R off by 4e-4 > 1e-4
    T[2] = REFLECTION
    T[3, 3, 0] = 1e-12  # the last row must be exact
    T[4, 0, 0] = np.nan
    T[5, :3, :3] *= 1 + 4e-5  # within 1e-4
    assert _rigid_problems(T, "grasp_pose", 10) == [
        f"sample {i}: grasp_pose is not a rigid transform" for i in (11, 12, 13, 14)]
    T[6:] = REFLECTION
    assert len(_rigid_problems(T.astype(np.float32), "object_pose", 0)) == 5
