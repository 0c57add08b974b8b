"""Render a text file (a terminal capture, e.g. ``--help``) as a small PNG: ``text_to_png.py IN OUT.png``."""

from __future__ import annotations

import sys
from pathlib import Path


def main() -> None:
    from PIL import Image, ImageDraw, ImageFont

    lines = Path(sys.argv[1]).read_text().splitlines()
    try:
        font = ImageFont.truetype("DejaVuSansMono.ttf", 12)
    except OSError:
        font = ImageFont.load_default()
    w = max(int(font.getlength(line)) for line in lines) + 16
    img = Image.new("L", (w, 15 * len(lines) + 16), 255)
    draw = ImageDraw.Draw(img)
    for i, line in enumerate(lines):
        draw.text((8, 8 + 15 * i), line, fill=0, font=font)
    img.save(sys.argv[2], optimize=True)


if __name__ == "__main__":
    main()
