"""Writes the case-study design files of examples/ from the paper's numbers (§3).

Where the paper is silent (support layout, handles, crossing order) the choices are
made here and written into each file's "description". Handles are placed where the
two panels pass closest to each other in their Stage II (twisted, uncoupled) shapes,
which is what a designer picking crossings in a model would do.

    python examples/generate.py          # rewrites examples/{trefoil,pentafoil,gridshell,twisted-truss}.json
"""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np

import interlace
from interlace.design import from_dict

HERE = Path(__file__).resolve().parent
TIMBER = {"E": 8.0e9, "nu": 0.3, "rho": 500.0}


def closest_points(a: np.ndarray, b: np.ndarray) -> tuple[np.ndarray, float]:
    """Midpoint and distance of the closest vertex pair of two polylines."""
    d = np.linalg.norm(a[:, None, :] - b[None, :, :], axis=2)
    i, j = np.unravel_index(np.argmin(d), d.shape)
    return 0.5 * (a[i] + b[j]), float(d[i, j])


def plan_crossing(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Midpoint of the two vertices nearest the crossing of two centrelines seen in plan."""
    d = np.linalg.norm(a[:, None, :2] - b[None, :, :2], axis=2)
    i, j = np.unravel_index(np.argmin(d), d.shape)
    return 0.5 * (a[i] + b[j])


def with_handles(doc: dict, crossings: list[tuple[str, str, float, str]], where: str = "closest") -> dict:
    """Adds overlaps (over, under, offset, kind) with handles from the Stage II shapes:
    where the two pass closest, where they cross in plan, or between their midspans."""
    base = dict(doc, overlaps=[])
    res = interlace.solve(from_dict(base), stages=("I", "II"))
    shapes = {p.name: p.vertices for p in res.stages["II"].panels}
    doc = dict(doc, overlaps=[])
    for over, under, offset, kind in crossings:
        a, b = shapes[over], shapes[under]
        if where == "midspan":
            h = 0.5 * (a[len(a) // 2] + b[len(b) // 2])
        elif where == "plan":
            h = plan_crossing(a, b)
        else:
            h = closest_points(a, b)[0]
        doc["overlaps"].append(
            {
                "over": over,
                "under": under,
                "handle": [round(float(v), 3) for v in h],
                "offset": offset,
                "kind": kind,
            }
        )
    return doc


def panel(name, length, start, end, width, thickness, twist, edges):
    return {
        "name": name,
        "length": length,
        "width": width,
        "thickness": thickness,
        "start": [round(float(v), 4) for v in start],
        "end": [round(float(v), 4) for v in end],
        "edges": edges,
        "twist_deg": list(twist),
    }


def trefoil(edges=60) -> dict:
    # Three chords of 8.5 m, 120° apart, each 1.2 m from the centre: every pair
    # crosses once, 2.08 m either side of midspan, alternating over/under.
    r, s = 1.2, 8.5
    panels = []
    for k in range(3):
        a = math.radians(90 + 120 * k)
        u = np.array([math.cos(a), math.sin(a), 0.0])
        nrm = np.array([math.cos(a - math.pi / 2), math.sin(a - math.pi / 2), 0.0])
        mid = r * nrm
        panels.append(
            panel(f"P{k + 1}", 14.0, mid - u * s / 2, mid + u * s / 2, 0.24, 0.015, (-15, -30), edges)
        )
    doc = {
        "name": "trefoil",
        "description": (
            "Paper §3.2 / Fig. 7: three 14 m timber panels 0.24 x 0.015 m spanning 8.5 m, twists (-15, -30) deg. "
            "Our choices (the paper is silent): the chords are 120 deg apart, each 1.2 m from the centre, so every "
            "pair crosses once 2.08 m from midspan; alternating order P1 > P2, P2 > P3, P3 > P1 (a trefoil knot "
            "diagram); stacked overlaps with a 0.05 m offset, small against the 0.24 m width, so the rod stages "
            "leave intersections for the shell stage. Handles at the closest approach of the Stage II shapes."
        ),
        "material": TIMBER,
        "panels": panels,
    }
    return with_handles(
        doc, [("P1", "P2", 0.05, "stacked"), ("P2", "P3", 0.05, "stacked"), ("P3", "P1", 0.05, "stacked")]
    )


def pentafoil(edges=60) -> dict:
    # A pentagram {5/2} of chords on a circle of 6.3 m. The two panel ends at each of
    # the five supports sit side by side, 0.8 m apart on the circle (a 0.65 m panel
    # each, plus room to rise): the span is then 11.72 m, against the paper's 11.8 m.
    R = 6.3
    shift = math.asin(0.4 / R)
    panels = []
    for k in range(5):
        a0 = math.radians(90 + 72 * k) + shift
        a1 = math.radians(90 + 72 * (k + 2)) - shift
        p0 = np.array([R * math.cos(a0), R * math.sin(a0), 0.0])
        p1 = np.array([R * math.cos(a1), R * math.sin(a1), 0.0])
        panels.append(panel(f"P{k + 1}", 14.0, p0, p1, 0.65, 0.03, (34, 34), edges))
    doc = {
        "name": "pentafoil",
        "description": (
            "Paper §3.3 / Fig. 8: five 14 m panels 0.65 x 0.03 m spanning 11.8 m, supports on a circle of radius "
            "6.3 m, twists (34, 34) deg. Our choices: the panels form a pentagram {5/2} (panel k from support k to "
            "support k+2, five supports 72 deg apart); the two panel ends at a support sit side by side 0.8 m apart "
            "on the circle, which makes the span 11.72 m instead of 11.8 m; the five crossings alternate over/under (a pentafoil knot diagram); stacked overlaps with a "
            "0.12 m offset, small against the 0.65 m width, so the shell stage has work to do."
        ),
        "material": TIMBER,
        "panels": panels,
    }
    # Panel k crosses k+1 and k+4 (mod 5); alternate: k over k+1.
    crossings = [(f"P{k + 1}", f"P{(k + 1) % 5 + 1}", 0.12, "stacked") for k in range(5)]
    return with_handles(doc, crossings)


def gridshell(edges=50) -> dict:
    # Two families of four panels on an elliptic plan: spans 6.25 m (outer) to 8.24 m,
    # the x family 1.5 m apart; every x panel over every y panel (a two-layer grid).
    ys = [-2.25, -0.75, 0.75, 2.25]
    span = lambda y: 8.46 * math.sqrt(1 - (y / 3.34) ** 2)  # noqa: E731
    panels = []
    for j, y in enumerate(ys):
        s = span(y)
        panels.append(panel(f"X{j + 1}", 10.0, (-s / 2, y, 0), (s / 2, y, 0), 0.24, 0.015, (90, 0), edges))
    for j, x in enumerate(ys):
        s = span(x)
        panels.append(panel(f"Y{j + 1}", 10.0, (x, -s / 2, 0), (x, s / 2, 0), 0.24, 0.015, (90, 0), edges))
    doc = {
        "name": "gridshell",
        "description": (
            "Paper §3.1 / Fig. 6: 10 m panels 0.24 x 0.015 m spanning 6.25-8.46 m, a 90 deg twist at the start of "
            "every panel, offset 0.2 m, stacked (aligned) overlaps. Our choices: two families of four panels, 1.5 m "
            "apart, on an elliptic plan (spans 6.25 and 8.24 m); the X family passes over the Y family at all 16 "
            "crossings, each handle where the two panels cross in plan."
        ),
        "material": TIMBER,
        "panels": panels,
    }
    crossings = [(f"X{i + 1}", f"Y{j + 1}", 0.2, "stacked") for i in range(4) for j in range(4)]
    return with_handles(doc, crossings, where="plan")


def twisted_truss(edges=40) -> dict:
    panels = [
        panel("E1", 6.8, (0, -0.35, 0), (6, -0.35, 0), 0.2, 0.01, (30, 30), edges),
        panel("E2", 6.8, (0, 0.35, 0), (6, 0.35, 0), 0.2, 0.01, (-30, -30), edges),
        panel("I1", 6.3, (0, -0.1, 0), (6, -0.1, 0), 0.2, 0.01, (-30, -30), edges),
        panel("I2", 6.3, (0, 0.1, 0), (6, 0.1, 0), 0.2, 0.01, (30, 30), edges),
    ]
    doc = {
        "name": "twisted-truss",
        "description": (
            "Paper §3.4 / Fig. 9: exterior panels 6.8 m, interior 6.3 m, span 6 m, 0.2 x 0.01 m, beam width 0.7 m "
            "axis to axis, proximity couplings only (no alignment): 0.7 m in the middle (between the two exterior "
            "panels) and 0.4 m at the two tops (each exterior panel to the interior one below it). Our choices: "
            "twists of +-30 deg at both ends, opposite on neighbouring panels; the interior panels stand inside, "
            "0.1 m either side of the axis; the couplings act at midspan."
        ),
        "material": TIMBER,
        "panels": panels,
    }
    couplings = [
        ("E1", "E2", 0.7, "proximity"),
        ("E1", "I1", 0.4, "proximity"),
        ("E2", "I2", 0.4, "proximity"),
    ]
    return with_handles(doc, couplings, where="midspan")


def main() -> None:
    for name, make in [
        ("trefoil", trefoil),
        ("pentafoil", pentafoil),
        ("gridshell", gridshell),
        ("twisted-truss", twisted_truss),
    ]:
        doc = make()
        (HERE / f"{name}.json").write_text(json.dumps(doc, indent=2) + "\n")
        print("wrote", name)


if __name__ == "__main__":
    main()
