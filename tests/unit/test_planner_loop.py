"""The shared planner loop, the coarse-then-bisect search and the rigid-transform check."""

from __future__ import annotations

import numpy as np
import pytest
import trimesh

from shared.errors import InvalidInput
from shared.geometry.pose import as_rigid, make_pose, not_rigid
from shared.grasping.closing import first_change, unit_steps
from shared.grasping.config import EvalConfig
from shared.grasping.planners import get_planner
from shared.grasping.planners.base import Candidate, PlannerBase, PlannerConfig
from shared.hands import load_hand
from shared.objects.model import ObjectModel, mass_properties

FAST = EvalConfig(ows_samples=30)
TOP_DOWN = make_pose(np.diag([1.0, -1.0, -1.0]), [0.0, 0.0, 0.05])  # approach -z, fingers close along y


@pytest.fixture(scope="module")
def panda():
    return load_hand("panda")


@pytest.fixture(scope="module")
def box():
    mesh = trimesh.creation.box((0.05, 0.05, 0.1))
    return ObjectModel(id="box", name="box", source="test", split="test", mesh=mesh,
                       mass=mass_properties(mesh), watertight=True)


@pytest.mark.parametrize("x0", [0.01, 0.3, 0.5, 0.77, 1.0])
@pytest.mark.parametrize("n, bisections", [(8, 6), (3, 0), (1, 10)])
def test_first_change_brackets_the_threshold(x0, n, bisections):
    calls = []

    def changed(x):
        calls.append(x)
        return x >= x0

    lo, hi = first_change(changed, unit_steps(n), bisections)
    assert hi is not None and lo < x0 <= hi
    assert hi - lo <= 1.0 / n / 2**bisections + 1e-15
    assert len(calls) == int(np.ceil(x0 * n - 1e-12)) + bisections


def test_first_change_without_change_and_with_start():
    assert first_change(lambda x: False, unit_steps(4), 5) == (1.0, None)
    assert first_change(lambda x: True, [0.1, 0.2], 0, start=-1.0) == (-1.0, 0.1)
    lo, hi = first_change(lambda x: x > 0.0, [0.1], 3, start=-0.1)
    assert lo == 0.0 and hi == pytest.approx(0.025)  # lo stays unchanged, hi changed


def test_rigid_check():
    R = make_pose(np.diag([1.0, -1.0, -1.0]), [0.1, 0.2, 0.3])
    assert as_rigid(R.tolist()).dtype == np.float64
    reflection = np.diag([1.0, 1.0, -1.0, 1.0])
    bad_row = R.copy()
    bad_row[3, 0] = 0.5
    stretched = R.copy()
    stretched[:3, :3] *= 1.01
    nan = R.copy()
    nan[0, 3] = np.nan
    assert not_rigid(np.stack([R, reflection, bad_row, stretched, nan])).tolist() == [
        False, True, True, True, True]
    with pytest.raises(InvalidInput, match="grasp pose must be a rigid transform"):
        as_rigid(reflection, "grasp pose")
    with pytest.raises(InvalidInput, match="phi must be a finite 4 x 4 matrix"):
        as_rigid(np.eye(3), "phi")
    with pytest.raises(InvalidInput, match="finite"):
        as_rigid(nan)
    # the tolerance is on R^T R: a rotation rounded to float32 passes
    assert not not_rigid(R.astype(np.float32))


class _Listed(PlannerBase):
    """A planner whose candidates are given: records how many it handed out."""

    name = "listed"

    def __init__(self, config, candidates):
        super().__init__(config)
        self.candidates = candidates
        self.drawn = 0

    def _retreat(self, hand):
        return 0.05, 0.01

    def _batches(self, obj, hand, rng, stats):
        def batch():
            for c in self.candidates:
                self.drawn += 1
                yield c

        while True:
            yield batch()


def test_loop_counts_attempts_and_stops_drawing(panda, box):
    shifted = TOP_DOWN.copy()
    shifted[0, 3] += 0.004  # within dedup_position of TOP_DOWN
    candidates = [Candidate(None), Candidate(TOP_DOWN, {"k": 1}), Candidate(shifted), Candidate(TOP_DOWN)]
    cfg = PlannerConfig(evaluation=FAST, dedup_position=0.01)
    planner = _Listed(cfg, candidates)
    result = planner.run(box, panda, 1, np.random.default_rng(0))
    assert len(result.grasps) == 1 and result.attempts == 2 and planner.drawn == 2
    assert result.grasps[0].meta["k"] == 1 and result.grasps[0].meta["planner"] == "listed"
    assert result.grasps[0].quality_normalized > 0

    planner = _Listed(cfg, candidates)
    result = planner.run(box, panda, 2, np.random.default_rng(0))  # the shifted copies are duplicates
    assert len(result.grasps) == 1
    assert result.attempts == 2 * cfg.max_attempts_per_grasp == planner.drawn
    assert result.stats["duplicates"] > 0 and result.stats["low_quality"] == 0


@pytest.mark.parametrize("planner", ["approach", "antipodal"])
def test_low_quality_grasps_are_not_counted_as_duplicates(panda, box, planner):
    cfg = {"evaluation": FAST.model_dump(), "min_quality": 10.0, "max_attempts_per_grasp": 5}
    result = get_planner(planner, cfg).run(box, panda, 4, np.random.default_rng(0))
    assert result.grasps == []
    assert result.stats["force_closure"] > 0
    assert result.stats["low_quality"] == result.stats["force_closure"]
    assert result.stats["duplicates"] == 0


def test_rigid_check_strict_mode_matches_a_max_abs_bound():
    rng = np.random.default_rng(0)
    T = np.tile(np.eye(4), (200, 1, 1))
    T[:, :3, :3] += rng.normal(scale=1e-4, size=(200, 3, 3))
    T[::7, 3, 2] = 1e-12
    err = np.abs(np.einsum("nji,njk->nik", T[:, :3, :3], T[:, :3, :3]) - np.eye(3)).max(axis=(1, 2))
    expected = (err > 2e-4) | (np.abs(T[:, 3] - [0, 0, 0, 1]).max(axis=1) > 0)
    assert 0 < expected.sum() < 200
    assert (not_rigid(T, 2e-4, rtol=0.0, row_atol=0.0) == expected).all()
