"""Names are data: panel and design names may hold any printable text, so where a
name becomes markup or a file name it passes through here."""

from __future__ import annotations

import contextlib
import re
import warnings
from collections.abc import Iterator

_MATHTEXT = re.compile(r"([$\\])")


def plot_text(name: str) -> str:
    """``name`` as literal text for matplotlib (``$`` and ``\\`` would start mathtext)."""
    return _MATHTEXT.sub(r"\\\1", name)


def safe_stem(name: str, limit: int = 100) -> str:
    """A file or folder name for ``name``: word characters, dots and dashes only, no
    leading dot, at most ``limit`` characters."""
    stem = re.sub(r"[^\w.-]", "_", name, flags=re.ASCII).strip(".")[:limit]
    return stem or "design"


@contextlib.contextmanager
def quiet_text() -> Iterator[None]:
    """Drawing names the font cannot show: a name in CJK or with an emoji is drawn with
    boxes where DejaVu Sans has no glyph (report.md holds it as given), and a very long
    one leaves the diagram's layout as it is; matplotlib warned of both at every draw, a
    screenful of source lines on the terminal for one run."""
    with warnings.catch_warnings():
        warnings.filterwarnings("ignore", r"Glyph \d+ .* missing from font", UserWarning)
        warnings.filterwarnings("ignore", "Tight layout not applied", UserWarning)
        yield
