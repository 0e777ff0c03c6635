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


# A UTM-like site origin (easting, northing, altitude), m.
SITE = (500_000.0, 5_000_000.0, 300.0)


@cache
def site() -> Result:
    """The crossing in site coordinates (``SITE`` added to every point), rod stages only."""
    d = crossing().to_dict()
    for p in d["panels"]:
        p["start"] = [a + b for a, b in zip(p["start"], SITE, strict=True)]
        p["end"] = [a + b for a, b in zip(p["end"], SITE, strict=True)]
    for o in d["overlaps"]:
        o["handle"] = [a + b for a, b in zip(o["handle"], SITE, strict=True)]
    return interlace.solve(interlace.from_dict(d), shell="never")
