"""Issue 12: training refuses a store with a deleted or truncated shard file (exit 2, naming the shard)
instead of training on all-zero images or failing with a raw traceback."""

from __future__ import annotations

import os
import shutil
import subprocess
import sys

import pytest

from shared.errors import StoreError
from tests.integration.test_train_support import write_tiny_store
from training.data import StoreDataset, check_stores


@pytest.fixture(scope="module")
def stores(tmp_path_factory):
    """``(intact, deleted, truncated)`` copies of a 3-object store of 3 shards; shard 1 damaged."""
    root = tmp_path_factory.mktemp("damaged")
    intact = write_tiny_store(str(root / "intact.zarr"), 16, 16, num_objects=3)
    deleted, truncated = str(root / "deleted.zarr"), str(root / "truncated.zarr")
    shutil.copytree(intact, deleted)
    shutil.copytree(intact, truncated)
    os.remove(os.path.join(deleted, "depth", "c", "1", "0", "0"))
    chunk = os.path.join(truncated, "depth", "c", "1", "0", "0")
    os.truncate(chunk, os.path.getsize(chunk) // 2)
    return intact, deleted, truncated


def test_damaged_stores_are_refused_naming_the_shard(stores):
    intact, deleted, truncated = stores
    check_stores([intact])
    assert StoreDataset([intact], "all").num_samples == 48
    with pytest.raises(StoreError, match=r"1 damaged shard\(s\) \[1\].*shard 1: data does not match"):
        StoreDataset([intact, deleted], "train")
    with pytest.raises(StoreError, match=r"shard 1: cannot read"):
        check_stores([truncated])


def test_cli_train_on_a_damaged_store_exits_2(stores, tmp_path):
    _, deleted, truncated = stores
    for url in (deleted, truncated):
        res = subprocess.run(
            [sys.executable, "-c", "from services.cli.main import main; main()", "train", "--data", url,
             "--epochs", "1", "--batch-size", "8", "--out", str(tmp_path / "models"), "--no-progress"],
            capture_output=True, text=True, timeout=300)
        err = " ".join(res.stderr.split())
        assert res.returncode == 2, res.stderr
        assert "refusing to train on a damaged store" in err and "shard 1" in err
        assert "Traceback" not in res.stderr
    assert not (tmp_path / "models").exists() or not any((tmp_path / "models").iterdir())
