from __future__ import annotations

import json
import math
from pathlib import Path

import pytest
from scipy.optimize import brentq
from scipy.special import ellipe, ellipk

import interlace
from interlace.design import from_dict


def pinned_elastica(length: float, span: float, ei: float) -> dict[str, float]:
    """The inextensible pinned–pinned elastica, first mode (physics.md §3)."""
    ratio = span / length

    def f(k):
        return 2 * ellipe(k * k) / ellipk(k * k) - 1 - ratio

    k = brentq(f, 1e-12, 1 - 1e-12)
    K = ellipk(k * k)
    return {
        "k": k,
        "height": length * k / K,
        "end_angle": 2 * math.asin(k),
        "thrust": 4 * K * K * ei / length**2,
        "max_curvature": 4 * k * K / length,
    }


def panel(name, length, start, end, edges=40, twist=(0.0, 0.0), width=0.24, thickness=0.015):
    return {
        "name": name,
        "length": length,
        "width": width,
        "thickness": thickness,
        "start": list(start),
        "end": list(end),
        "edges": edges,
        "twist_deg": list(twist),
    }


def design(panels, overlaps=(), **top):
    return from_dict({"panels": list(panels), "overlaps": list(overlaps), **top})


@pytest.fixture
def crossing_pair():
    """Two 8 m panels over 6 m crossing at right angles, twisted, A over B."""

    def make(kind="stacked", offset=0.2, edges=30, twist=(20.0, -10.0)):
        return design(
            [
                panel("A", 8.0, (0, 0, 0), (6, 0, 0), edges, twist),
                panel("B", 8.0, (3, -3, 0), (3, 3, 0), edges, (-twist[0], twist[1])),
            ],
            [{"over": "A", "under": "B", "handle": [3, 0, 2.3], "offset": offset, "kind": kind}],
        )

    return make


@pytest.fixture
def solve():
    return interlace.solve


def big_design(tmp_path: Path) -> Path:
    """A design whose Stage I takes seconds (2.5 s on a quiet machine, iterations of
    ~0.5 s), for the tests that stop a run mid-solve: the 11 panels of Fig. 2 and a copy
    of them 20 m aside, 2000 edges each."""
    root = Path(__file__).resolve().parent.parent
    d = json.loads((root / "examples" / "fig2-zero-twist.json").read_text())
    copies = []
    for p in d["panels"]:
        p["edges"] = 2000
        q = json.loads(json.dumps(p))
        q["name"] = f"{p['name']}-copy"
        q["start"][1] += 20.0
        q["end"][1] += 20.0
        copies.append(q)
    d["panels"] += copies
    path = tmp_path / "big.json"
    path.write_text(json.dumps(d))
    return path
