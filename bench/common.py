"""What the benchmarks share: their report (printed and optionally saved as JSON)."""

from __future__ import annotations

import json
from pathlib import Path


def emit(results: dict, json_path: str | Path | None = None) -> dict:
    """Print ``results`` as indented JSON and write the same text to ``json_path`` when given; ``results``."""
    text = json.dumps(results, indent=2)
    print(text)
    if json_path:
        Path(json_path).write_text(text)
    return results
