"""shared.home: the settings a child process takes from its parent (one helper for pools and loaders)."""

from __future__ import annotations

import os

from shared.home import apply_forwarded_env, forwarded_env


def test_forwarded_env_takes_only_depthgrasp_and_aws_settings(monkeypatch):
    monkeypatch.setenv("DEPTHGRASP_HOME", "/some/home")
    monkeypatch.setenv("AWS_REGION", "eu-1")
    monkeypatch.setenv("OTHER_SETTING", "x")
    env = forwarded_env()
    assert env["DEPTHGRASP_HOME"] == "/some/home" and env["AWS_REGION"] == "eu-1"
    assert "OTHER_SETTING" not in env


def test_apply_forwarded_env_makes_the_child_settings_exactly_the_parents(monkeypatch):
    # a copy stands in for the environment: the real one (DEPTHGRASP_HOME of the tests) is left alone
    monkeypatch.setattr(os, "environ", {**os.environ, "DEPTHGRASP_STALE": "from an older forkserver",
                                        "OTHER_SETTING": "kept"})
    apply_forwarded_env({"DEPTHGRASP_HOME": "/parent/home"})
    assert os.environ["DEPTHGRASP_HOME"] == "/parent/home"
    assert "DEPTHGRASP_STALE" not in os.environ
    assert os.environ["OTHER_SETTING"] == "kept"
