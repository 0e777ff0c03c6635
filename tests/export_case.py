"""Small solved designs shared by the export tests (solved once per test session)."""

from __future__ import annotations

from functools import cache

from conftest import design, panel

import interlace
from interlace.result import Result


def crossing(edges: int = 16):
    """Two 8 m panels over 6 m crossing at right angles, twisted, A over B."""
    return design(
        [
            panel("A", 8.0, (0, 0, 0), (6, 0, 0), edges, (20.0, -10.0)),
            panel("B", 8.0, (3, -3, 0), (3, 3, 0), edges, (-20.0, -10.0)),
        ],
        [{"over": "A", "under": "B", "handle": [3, 0, 2.3], "offset": 0.2}],
        name="crossing",
    )


@cache
def rods() -> Result:
    """Stages I–III, no shell stage."""
    return interlace.solve(crossing(), shell="never")


@cache
def shelled() -> Result:
    """Stages I–III and the shell stage (run whether or not the panels cross)."""
    return interlace.solve(crossing(), shell="always")
