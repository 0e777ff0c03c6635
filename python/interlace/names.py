"""Names are data: panel and design names may hold any printable text, so where a
name becomes markup or a file name it passes through here."""

from __future__ import annotations

import re

_MATHTEXT = re.compile(r"([$\\])")


def plot_text(name: str) -> str:
    """``name`` as literal text for matplotlib (``$`` and ``\\`` would start mathtext)."""
    return _MATHTEXT.sub(r"\\\1", name)


def safe_stem(name: str, limit: int = 100) -> str:
    """A file or folder name for ``name``: word characters, dots and dashes only, no
    leading dot, at most ``limit`` characters."""
    stem = re.sub(r"[^\w.-]", "_", name, flags=re.ASCII).strip(".")[:limit]
    return stem or "design"
