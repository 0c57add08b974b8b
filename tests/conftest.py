"""Test-wide fixtures. Every test runs with its own DEPTHGRASP_HOME under tmp_path."""

from __future__ import annotations

from pathlib import Path

import pytest

pytest_plugins = ["tests.s3server"]

SHARED_DIR = Path(__file__).resolve().parents[2] / "shared"
YCB_DIR = SHARED_DIR / "objects" / "ycb"


@pytest.fixture(autouse=True)
def isolated_home(tmp_path_factory, monkeypatch):
    """Point DEPTHGRASP_HOME at a fresh folder so no test sees another's state."""
    home = tmp_path_factory.mktemp("dg_home")
    monkeypatch.setenv("DEPTHGRASP_HOME", str(home))
    return home


@pytest.fixture(scope="session")
def ycb_dir() -> Path:
    """The unseen YCB evaluation meshes (../shared/objects/ycb); skips when absent."""
    if not YCB_DIR.is_dir() or not any(YCB_DIR.glob("*.obj")):
        pytest.skip(f"YCB meshes not found at ../shared/objects/ycb (looked in {YCB_DIR.name})")
    return YCB_DIR
