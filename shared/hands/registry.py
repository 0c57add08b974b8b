"""Finding hands: the built-in hand files (``shared/hands/data/*.yaml``) and the user's
(``HOME/hands/*.yaml``), or any hand file given by path."""

from __future__ import annotations

from functools import lru_cache
from pathlib import Path

from shared.errors import NotFound
from shared.hands.description import read_hand_file
from shared.hands.hand import Hand

DATA_DIR = Path(__file__).resolve().parent / "data"
HAND_SUFFIXES = (".yaml", ".yml")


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
