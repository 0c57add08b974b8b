"""Issue 12: task payloads are bounded and a hand is the name of an installed hand, never a path."""

from __future__ import annotations

import shutil

import pytest
from pydantic import ValidationError

from shared.contract import (
    MAX_PLANNED_GRASPS,
    GenerateShardPayload,
    PlanObjectPayload,
    TrainPayload,
)
from shared.errors import InvalidInput, NotFound
from shared.hands.registry import DATA_DIR, check_hand_name, load_hand_named, user_hand_dir


@pytest.mark.parametrize("hand", ["/etc/passwd", "../../etc/passwd", "panda.yaml", "./panda", ".hidden",
                                  "a\\b", "", "x" * 65, "pan da", 3])
def test_a_hand_is_never_a_path(hand):
    with pytest.raises(InvalidInput, match="name of an installed hand"):
        check_hand_name(hand)
    with pytest.raises(ValidationError, match="hand"):
        PlanObjectPayload(object_id="box", hand=hand)


def test_installed_hands_only_builtin_and_user():
    assert check_hand_name("panda") == "panda"
    with pytest.raises(NotFound, match="installed hands: panda"):
        check_hand_name("robotiq")
    with pytest.raises(ValidationError, match="unknown hand 'robotiq'"):
        PlanObjectPayload(object_id="box", hand="robotiq")
    shutil.copy(DATA_DIR / "panda.yaml", user_hand_dir() / "my_gripper.yaml")  # installed by the user
    assert PlanObjectPayload(object_id="box", hand="my_gripper").hand == "my_gripper"
    assert load_hand_named("my_gripper").name


def test_plan_payload_bounds():
    assert PlanObjectPayload(object_id="box", count=MAX_PLANNED_GRASPS).count == MAX_PLANNED_GRASPS
    for bad in (dict(count=10**9), dict(count=0), dict(seed=-1), dict(seed=2**64), dict(planner=""),
                dict(planner="p" * 65), dict(object_id=""), dict(object_id="o" * 257)):
        with pytest.raises(ValidationError):
            PlanObjectPayload(**{"object_id": "box", **bad})


def test_shard_and_train_payload_bounds():
    with pytest.raises(ValidationError):
        GenerateShardPayload(store_url="s3://b/" + "x" * 3000, shard_index=0)
    with pytest.raises(ValidationError):
        GenerateShardPayload(store_url="s3://b/x", shard_index=10**12)
    assert TrainPayload(config={"data": ["s3://b/x"], "epochs": 2}).config["epochs"] == 2
    with pytest.raises(ValidationError, match="bytes of JSON"):
        TrainPayload(config={"data": ["x" * 70_000]})
    nested: dict = {}
    inner = nested
    for _ in range(3000):
        inner["a"] = {}
        inner = inner["a"]
    with pytest.raises(ValidationError, match="nested too deeply"):
        TrainPayload(config=nested)


def test_workers_reject_a_bad_payload_with_a_readable_error():
    from workers.payloads import parse_payload

    with pytest.raises(ValueError, match="(?s)invalid PlanObjectPayload.*not a path"):
        parse_payload(PlanObjectPayload, {"object_id": "box", "hand": "/etc/passwd"})
    with pytest.raises(ValueError, match="(?s)invalid PlanObjectPayload.*count"):
        parse_payload(PlanObjectPayload, {"object_id": "box", "count": 10**9})
