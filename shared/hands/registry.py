"""Finding hands: the built-in hand files (``shared/hands/data/*.yaml``) and the user's
(``HOME/hands/*.yaml``), or any hand file given by path (the CLI only).

Task payloads and API requests name an installed hand, never a path: they validate it with
:func:`check_hand_name` (``shared.contract.HandName`` wraps it for pydantic models).
"""

from __future__ import annotations

import re
from functools import lru_cache
from pathlib import Path

from shared.errors import InvalidInput, NotFound
from shared.hands.description import read_hand_file
from shared.hands.hand import Hand

DATA_DIR = Path(__file__).resolve().parent / "data"
HAND_SUFFIXES = (".yaml", ".yml")
#: what a hand name may look like: a file stem, no separator, no leading dot, at most 64 characters
HAND_NAME_PATTERN = r"^[A-Za-z0-9][A-Za-z0-9_-]{0,63}$"
_HAND_NAME = re.compile(HAND_NAME_PATTERN)


def user_hand_dir() -> Path:
    """``HOME/hands``: hand files dropped here are listed and loadable by name."""
    from shared.home import subdir

    return subdir("hands")


def hand_files() -> dict[str, Path]:
    """Hand name (file stem) -> hand file; a user file shadows a built-in one of the same name."""
    files: dict[str, Path] = {}
    for folder in (DATA_DIR, user_hand_dir()):
        for path in sorted(folder.iterdir()):
            if path.suffix in HAND_SUFFIXES and path.is_file():
                files[path.stem] = path
    return files


def list_hands() -> list[str]:
    """Names of the known hands, sorted."""
    return sorted(hand_files())


def check_hand_name(name: object) -> str:
    """``name`` when it names an installed hand (:func:`list_hands`); never a path.

    :class:`InvalidInput` when it is not a hand name at all (a path, ``..``, empty, too long, not a
    string), :class:`NotFound` (listing the installed hands) when no such hand is installed.
    """
    if not isinstance(name, str) or not _HAND_NAME.match(name):
        shown = repr(name) if len(repr(name)) <= 80 else repr(name)[:77] + "..."
        raise InvalidInput(f"hand must be the name of an installed hand (letters, digits, _ and -), "
                           f"not a path: got {shown}")
    known = list_hands()
    if name not in known:
        raise NotFound(f"unknown hand {name!r}; installed hands: {', '.join(known) or 'none'}")
    return name


def load_hand_named(name: object) -> Hand:
    """The installed hand ``name`` (:func:`check_hand_name`, then :func:`load_hand`); for payloads."""
    return load_hand(check_hand_name(name))


def load_hand(name_or_path: str | Path) -> Hand:
    """A :class:`Hand` by name (see :func:`list_hands`) or from a hand file path.

    ``NotFound`` (listing the known hands) for an unknown name; ``InvalidInput`` for a bad file.
    Hands are cached per file and modification time, so repeated loads are cheap.
    """
    text = str(name_or_path)
    path = Path(text).expanduser()
    if path.suffix in HAND_SUFFIXES or path.is_file() or "/" in text:
        if not path.is_file():
            raise NotFound(f"hand file {text} does not exist")
    else:
        files = hand_files()
        if text not in files:
            raise NotFound(f"unknown hand {text!r}; known hands: {', '.join(sorted(files)) or 'none'}")
        path = files[text]
    path = path.resolve()
    return _load_cached(str(path), path.stat().st_mtime_ns)


@lru_cache(maxsize=32)
def _load_cached(path: str, mtime_ns: int) -> Hand:
    desc = read_hand_file(path)
    builtin = Path(path).parent == DATA_DIR
    return Hand(desc, base_dir=Path(path).parent, source="builtin" if builtin else path)
