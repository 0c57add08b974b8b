"""The depthgrasp home folder: every piece of state lives below it.

``DEPTHGRASP_HOME`` selects it (default: ``$XDG_DATA_HOME/depthgrasp`` or
``~/.local/share/depthgrasp``). Layout::

    HOME/catalogue/objects.json     user-added objects
    HOME/catalogue/meshes/ID.ply     imported meshes (cleaned, metres)
    HOME/cache/objects/ID/           derived data per object (mass properties, ...)
    HOME/cache/grasps/               planned grasps per (object, hand, planner config)
    HOME/stores/                     default local sample stores
    HOME/models/                     the model registry
"""

from __future__ import annotations

import os
from pathlib import Path


def home() -> Path:
    """Return the home folder, created if missing."""
    env = os.environ.get("DEPTHGRASP_HOME")
    if env:
        root = Path(env).expanduser()
    else:
        base = os.environ.get("XDG_DATA_HOME") or str(Path.home() / ".local" / "share")
        root = Path(base) / "depthgrasp"
    root.mkdir(parents=True, exist_ok=True)
    return root


def subdir(*parts: str) -> Path:
    """Return ``home()/parts...``, created if missing."""
    path = home().joinpath(*parts)
    path.mkdir(parents=True, exist_ok=True)
    return path


#: the prefixes of the settings a child process (pool worker, DataLoader worker) takes from its parent
FORWARDED_PREFIXES = ("DEPTHGRASP_", "AWS_")


def forwarded_env() -> dict[str, str]:
    """This process's ``DEPTHGRASP_*`` and ``AWS_*`` settings, for :func:`apply_forwarded_env` in a child.

    Needed where children do not inherit the current environment: a forkserver started earlier forks
    them with its own, older one."""
    return {k: v for k, v in os.environ.items() if k.startswith(FORWARDED_PREFIXES)}


def apply_forwarded_env(env: dict[str, str]) -> None:
    """In a child: make its ``DEPTHGRASP_*`` / ``AWS_*`` settings exactly ``env`` (from
    :func:`forwarded_env` in the parent): ones the parent lacks are removed, the others set."""
    for key in [k for k in os.environ if k.startswith(FORWARDED_PREFIXES) and k not in env]:
        del os.environ[key]
    os.environ.update(env)


def usable_cores() -> int:
    """Cores this process may run on (its CPU affinity; ``os.cpu_count()`` where unreadable), >= 1."""
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except (AttributeError, OSError):  # not Linux
        return max(1, os.cpu_count() or 1)
