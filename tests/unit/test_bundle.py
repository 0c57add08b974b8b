"""A bundled model's record carries no folder of the machine that trained it."""

from training.predictor import portable_record


def test_portable_record_drops_local_folders_keeps_urls():
    record = {
        "id": "m",
        "config": {"data": ["/somewhere/stores/a", "s3://bucket/b"], "out": "/somewhere/models"},
        "datasets": [{"url": "/somewhere/stores/a", "num_samples": 3}, {"url": "s3://bucket/b"}],
    }
    out = portable_record(record)
    assert out["config"]["data"] == ["a", "s3://bucket/b"]
    assert out["config"]["out"] is None
    assert [d["url"] for d in out["datasets"]] == ["a", "s3://bucket/b"]
    assert out["datasets"][0]["num_samples"] == 3
    assert record["config"]["data"][0] == "/somewhere/stores/a"  # the input is not modified
