"""Text and colours on the frames (Pillow): the default font at a size, text placed by an
anchor point (with Pillow's bitmap font too, which has no anchors), and RGBA in [0, 1] as the
0-255 RGB that is drawn (the same rounding everywhere, so that a GIF keeps it exact)."""

from __future__ import annotations


def font(size_px: int):
    """Pillow's default font at ``size_px`` (a fixed bitmap font on Pillow < 10.1)."""
    from PIL import ImageFont

    try:
        return ImageFont.load_default(size=size_px)
    except TypeError:  # Pillow < 10.1
        return ImageFont.load_default()


def font_px(f) -> int:
    """Height of a line of ``f`` (px)."""
    return int(getattr(f, "size", 11))


def text_at(draw, xy: tuple[float, float], s: str, f, anchor: str = "la", **kw) -> None:
    """Draw ``s`` with its ``anchor`` point at ``xy``: ``l``/``m``/``r`` horizontally (left,
    middle, right), ``a``/``m``/``d`` vertically (top, middle, bottom)."""
    x0, y0, x1, y1 = draw.textbbox((0, 0), s, font=f, stroke_width=kw.get("stroke_width", 0))
    w, h = x1 - x0, y1 - y0
    x = xy[0] - {"l": 0.0, "m": w / 2, "r": w}[anchor[0]] - x0
    y = xy[1] - {"a": 0.0, "m": h / 2, "d": h}[anchor[1]] - y0
    draw.text((x, y), s, font=f, **kw)


def rgb255(rgba) -> tuple[int, int, int]:
    """The 0-255 RGB of a colour given in [0, 1]."""
    return tuple(int(round(255 * c)) for c in rgba[:3])
