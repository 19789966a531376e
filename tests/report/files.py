"""Checks that a report file is what its name says: a decodable PNG of a given size, a PDF."""

from __future__ import annotations

import re
import struct
from pathlib import Path

from PIL import Image

PNG_SIGNATURE = b"\x89PNG\r\n\x1a\n"


def png_size(path: Path) -> tuple[int, int]:
    """``(width, height)`` of a PNG file, after checking its signature, that its header chunk
    agrees with what Pillow decodes and that the image is not blank (some dark pixel)."""
    data = path.read_bytes()
    assert data[:8] == PNG_SIGNATURE, f"{path.name}: not a PNG"
    assert data[12:16] == b"IHDR", f"{path.name}: no IHDR chunk first"
    w, h = struct.unpack(">II", data[16:24])
    with Image.open(path) as im:
        im.load()  # decodes every pixel: fails on a truncated file
        assert im.format == "PNG" and im.size == (w, h)
        assert im.convert("L").getextrema()[0] < 128, f"{path.name} looks blank"
    return w, h


def assert_pdf(path: Path) -> None:
    """A complete PDF: the header, at least one page and the end-of-file marker."""
    data = path.read_bytes()
    assert data.startswith(b"%PDF-"), f"{path.name}: not a PDF"
    assert b"%%EOF" in data[-64:], f"{path.name}: truncated PDF"
    assert re.search(rb"/Type\s*/Page\b", data), f"{path.name}: no page"


def html_image_sizes(html: str) -> dict[str, tuple[int, int]]:
    """Figure name -> ``(width, height)`` of its embedded ``<img>`` in report.html."""
    pat = r'<figure id="fig-([\w-]+)"><img alt="[^"]*" width="(\d+)" height="(\d+)"'
    return {m[0]: (int(m[1]), int(m[2])) for m in re.findall(pat, html)}


def _cells(line: str) -> list[str]:
    return [c.strip() for c in re.split(r"(?<!\\)\|", line.strip()[1:-1])]


def markdown_table(md: str, heading: str) -> list[dict[str, str]]:
    """The rows of the first Markdown table after the line ``heading`` (header -> cell)."""
    lines = md.splitlines()
    start = lines.index(heading) + 1
    while not lines[start].startswith("|"):
        start += 1
    end = start
    while end < len(lines) and lines[end].startswith("|"):
        end += 1
    header = _cells(lines[start])
    return [dict(zip(header, _cells(ln), strict=True)) for ln in lines[start + 2 : end]]
