"""Paths as a message shows them: control characters (a newline, an escape sequence, a byte
that is not UTF-8) escaped, so that a hostile file name can neither break the one-line
message nor drive the terminal."""

from __future__ import annotations

import os
import unicodedata


def _escape(ch: str) -> str:
    code = ord(ch)
    if 0xDC80 <= code <= 0xDCFF:  # a byte that is not UTF-8 (surrogateescape)
        return f"\\x{code - 0xDC00:02x}"
    return {"\n": "\\n", "\r": "\\r", "\t": "\\t"}.get(ch) or (
        f"\\x{code:02x}" if code < 0x100 else f"\\u{code:04x}"
    )


def shown(path: str | os.PathLike | None) -> str:
    """``path`` as text for a message: every control or unprintable character (Unicode
    categories Cc, Cf, Cs, Zl, Zp) written as an escape (``\\n``, ``\\x1b``, ``\\u2028``);
    the rest as it is. ``shown("a\\nb")`` is ``a\\\\nb`` (backslash, ``n``)."""
    if path is None:
        return "None"
    text = os.fsdecode(path) if not isinstance(path, str) else path
    if text.isprintable():
        return text
    return "".join(
        _escape(c) if unicodedata.category(c) in ("Cc", "Cf", "Cs", "Zl", "Zp") else c for c in text
    )
