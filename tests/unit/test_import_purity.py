"""``shared`` is the pure domain library: importing all of it pulls in no service or ML framework."""

import subprocess
import sys

FORBIDDEN = ("fastapi", "celery", "redis", "torch", "uvicorn")

SCRIPT = r"""
import importlib, pkgutil, sys, json
import shared
names = [m.name for m in pkgutil.walk_packages(shared.__path__, "shared.")]
for name in names:
    importlib.import_module(name)
forbidden = set(sys.argv[1].split(","))
loaded = sorted(k for k in sys.modules if k.split(".")[0] in forbidden)
print(json.dumps({"modules": names, "loaded": loaded}))
"""


def test_shared_imports_without_services_or_torch():
    cmd = [sys.executable, "-c", SCRIPT, ",".join(FORBIDDEN)]
    out = subprocess.run(cmd, capture_output=True, text=True, timeout=120)
    assert out.returncode == 0, out.stderr
    import json

    result = json.loads(out.stdout.strip().splitlines()[-1])
    assert len(result["modules"]) >= 5, result["modules"]
    assert result["loaded"] == [], f"shared pulls in {result['loaded']}"


def test_services_and_workers_do_not_import_each_other():
    import pathlib
    import re

    root = pathlib.Path(__file__).resolve().parents[2]
    for pkg, other in (("services", "workers"), ("workers", "services")):
        for path in (root / pkg).rglob("*.py"):
            text = path.read_text()
            assert not re.search(rf"^\s*(from|import)\s+{other}\b", text, re.M), f"{path} imports {other}"
