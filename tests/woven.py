"""Woven designs built in code (not shipped): a 3 × 3 basket weave with alternating order
and two strips braided with three inversions. Handles sit on the panels' Stage II shapes
at each crossing, so the rod stages pair the vertices there."""

from __future__ import annotations

from typing import Any

import numpy as np

from interlace.design import Design, from_dict
from interlace.stages import run_stages

MATERIAL = {"E": 8.0e9, "nu": 0.3, "rho": 500.0}


def _plan_crossing(a: np.ndarray, b: np.ndarray) -> np.ndarray | None:
    """Where two centrelines cross in plan: the midpoint of their two points there, or
    None where no segments of theirs cross."""
    for i in range(len(a) - 1):
        for j in range(len(b) - 1):
            p, r = a[i, :2], a[i + 1, :2] - a[i, :2]
            q, s = b[j, :2], b[j + 1, :2] - b[j, :2]
            den = r[0] * s[1] - r[1] * s[0]
            if den == 0.0:
                continue
            t = ((q[0] - p[0]) * s[1] - (q[1] - p[1]) * s[0]) / den
            u = ((q[0] - p[0]) * r[1] - (q[1] - p[1]) * r[0]) / den
            if 0.0 <= t <= 1.0 and 0.0 <= u <= 1.0:
                return 0.5 * (a[i] + t * (a[i + 1] - a[i]) + b[j] + u * (b[j + 1] - b[j]))
    return None


def _handles(
    panels: list[dict[str, Any]], crossings: list[tuple[str, str, float]], at: str = "closest"
) -> list[dict[str, Any]]:
    """Stacked overlaps (over, under, offset) with the handle midway between the two panels'
    Stage II centrelines where they come closest (``at="closest"``: the closest pair of
    vertices in plan; the panels cross or run side by side there) or where they cross in
    plan (``at="plan"``)."""
    d = from_dict({"material": MATERIAL, "panels": panels})
    _, res = run_stages(d, ("I", "II"))
    shape = {p.name: s.vertices for p, s in zip(d.panels, res["II"].panels, strict=True)}
    out = []
    for over, under, offset in crossings:
        a, b = shape[over], shape[under]
        h = _plan_crossing(a, b) if at == "plan" else None
        if h is None:
            dist = np.linalg.norm(a[:, None, :2] - b[None, :, :2], axis=2)
            i, j = np.unravel_index(np.argmin(dist), dist.shape)
            h = 0.5 * (a[i] + b[j])
        out.append({"over": over, "under": under, "handle": [float(c) for c in h], "offset": offset})
    return out


def basket_weave(edges: int = 30) -> Design:
    """Three panels along x and three along y over a 5 m square, crossing at 9 places with
    alternating order (X_i over Y_j where i + j is even)."""
    return basket(edges=edges)


def basket(
    n: int = 3,
    edges: int = 30,
    spacing: float = 0.9,
    width: float = 0.2,
    thickness: float = 0.01,
    offset: float = 0.03,
    span: float = 5.0,
    length: float = 6.0,
    handles: str = "closest",
) -> Design:
    """n panels along x and n along y, ``spacing`` apart, each ``length`` long over
    ``span``, crossing at n² places with alternating order (X_i over Y_j where i + j is
    even), every overlap stacked at ``offset``, its handle placed as ``handles`` says
    (see ``_handles``)."""
    panels = []
    common = {"length": length, "width": width, "thickness": thickness, "edges": edges}
    for k in range(n):
        c = spacing * (k - (n - 1) / 2)
        panels.append({"name": f"X{k}", "start": [-span / 2, c, 0.0], "end": [span / 2, c, 0.0], **common})
        panels.append({"name": f"Y{k}", "start": [c, -span / 2, 0.0], "end": [c, span / 2, 0.0], **common})
    crossings = []
    for i in range(n):
        for j in range(n):
            x, y = f"X{i}", f"Y{j}"
            crossings.append((x, y, offset) if (i + j) % 2 == 0 else (y, x, offset))
    return _crossings(panels, crossings, "basket-weave", handles)


def braided_strips(edges: int = 40, spacing: float = 0.1, inversions: int = 3) -> Design:
    """Two strips side by side (their widths overlap in plan where ``spacing`` < 0.2 m),
    coupled every 1.5 m with alternating order: A > B, B > A, A > B, ... over a span of
    1.5 m × (inversions + 1), each 1 m longer than its span. Between the couplings each
    must pass through the other's width, which Stage III does not see and the shell stage
    resolves. The default is the three inversions over 6 m."""
    span = 1.5 * (inversions + 1)
    common = {"length": span + 1.0, "width": 0.2, "thickness": 0.01, "edges": edges}
    panels = [
        {"name": "A", "start": [0.0, -spacing / 2, 0.0], "end": [span, -spacing / 2, 0.0], **common},
        {"name": "B", "start": [0.0, spacing / 2, 0.0], "end": [span, spacing / 2, 0.0], **common},
    ]
    d = from_dict({"material": MATERIAL, "panels": panels})
    _, res = run_stages(d, ("I", "II"))
    a, b = (s.vertices for s in res["II"].panels)
    overlaps = []
    for k in range(inversions):
        x = 1.5 * (k + 1)
        over, under = ("A", "B") if k % 2 == 0 else ("B", "A")
        i, j = np.argmin(np.abs(a[:, 0] - x)), np.argmin(np.abs(b[:, 0] - x))
        h = 0.5 * (a[i] + b[j])
        overlaps.append({"over": over, "under": under, "handle": [float(c) for c in h], "offset": 0.03})
    return from_dict({"name": "braided-strips", "material": MATERIAL, "panels": panels, "overlaps": overlaps})


def _crossings(
    panels: list[dict[str, Any]], crossings: list[tuple[str, str, float]], name: str, at: str = "closest"
) -> Design:
    return from_dict(
        {"name": name, "material": MATERIAL, "panels": panels, "overlaps": _handles(panels, crossings, at)}
    )
