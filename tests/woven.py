"""Woven designs built in code (not shipped): basket weaves with alternating order, strips
braided with any number of inversions, a triaxial (kagome) weave and stars of chords
that all cross each other. Handles sit on the panels' Stage II shapes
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


def triaxial_weave(
    n: int = 3,
    edges: int = 40,
    spacing: float = 1.0,
    radius: float = 3.2,
    rise: float = 1.25,
    width: float = 0.18,
    thickness: float = 0.01,
    offset: float = 0.03,
    shift: float = 0.5,
    orders: str = "alternate",
    handles: str = "closest",
) -> Design:
    """A triaxial (kagome) weave: three families of ``n`` parallel strips, 60° apart and
    ``spacing`` apart, each a chord of a circle of ``radius`` (the shorter than 2.5 m
    left out), ``rise`` × its span long; the third family shifted by ``shift`` × spacing.
    The families are centred, so the third runs through the others' crossings where
    shift − (n − 1)/2 is a whole number: the default 0.5 keeps three strips from crossing
    at one point for odd n, and makes them cross by threes for even n (n = 4: at 12
    points). Every crossing is a stacked overlap at ``offset``, the order alternating
    along every strip (``orders="alternate"``, :func:`_alternating`) or from the parity
    of the two strips' indices (``"parity"``: the earlier family's strip over where the
    sum is even), its handle placed as ``handles`` says (see ``_handles``)."""
    panels: list[dict[str, Any]] = []
    lines = []
    for fam in range(3):
        a = np.radians(60.0 * fam)
        u, nrm = np.array([np.cos(a), np.sin(a), 0.0]), np.array([-np.sin(a), np.cos(a), 0.0])
        for i in range(n):
            c = spacing * (i - (n - 1) / 2) + (shift * spacing if fam == 2 else 0.0)
            half = float(np.sqrt(max(radius**2 - c**2, 0.0)))
            if 2 * half < 2.5:
                continue
            p0, p1 = c * nrm - half * u, c * nrm + half * u
            name = f"{'ABC'[fam]}{i}"
            panels.append({
                "name": name, "length": round(2 * half * rise, 4), "width": width, "thickness": thickness,
                "start": [round(float(v), 4) for v in p0], "end": [round(float(v), 4) for v in p1], "edges": edges,
            })
            lines.append((name, fam, p0[:2], p1[:2]))
    found = []  # (strip a, strip b, a's parameter, b's parameter) at each crossing
    for x, (na, fa, a0, a1) in enumerate(lines):
        for nb, fb, b0, b1 in lines[x + 1:]:
            if fa == fb:
                continue
            t, s = np.linalg.solve(np.array([a1 - a0, b0 - b1]).T, b0 - a0)
            if 0.0 < t < 1.0 and 0.0 < s < 1.0:  # every crossing inside the circle
                found.append((na, nb, float(t), float(s)))
    if orders not in ("alternate", "parity"):
        raise ValueError(f"orders={orders!r}: 'alternate' or 'parity'")
    order = _alternating(found) if orders == "alternate" else _parity(found)
    crossings = [(a, b, offset) if over else (b, a, offset) for a, b, over in order]
    return _crossings(panels, crossings, "triaxial-weave", handles)


def _parity(found: list[tuple[str, str, float, float]]) -> list[tuple[str, str, bool]]:
    """a over b at each crossing (a, b, ...) where the sum of the strips' indices is even."""
    return [(a, b, (int(a[1:]) + int(b[1:])) % 2 == 0) for a, b, _, _ in found]


def _alternating(found: list[tuple[str, str, float, float]]) -> list[tuple[str, str, bool]]:
    """Over/under at each crossing (a, b, t_a, t_b) so that along every strip the order
    alternates: a is over at its k-th crossing iff k + σ_a is even, with the strips'
    parities σ chosen by a breadth-first search so that one of the two is over at each
    crossing (a line arrangement always admits one). Raises ValueError if none exists."""
    rank: dict[tuple[str, int], int] = {}
    for strip in {n for a, b, _, _ in found for n in (a, b)}:
        mine = sorted((t if a == strip else s, j) for j, (a, b, t, s) in enumerate(found) if strip in (a, b))
        for k, (_, j) in enumerate(mine):
            rank[(strip, j)] = k
    sigma: dict[str, int] = {}
    for a0, *_ in found:
        if a0 in sigma:
            continue
        sigma[a0], todo = 0, [a0]
        while todo:
            x = todo.pop()
            for j, (a, b, _, _) in enumerate(found):
                if x not in (a, b):
                    continue
                y = b if x == a else a
                want = (1 + rank[(x, j)] + rank[(y, j)] + sigma[x]) % 2
                if y not in sigma:
                    sigma[y] = want
                    todo.append(y)
                elif sigma[y] != want:
                    raise ValueError(f"no alternating order: strips {x} and {y}")
    return [(a, b, (rank[(a, j)] + sigma[a]) % 2 == 0) for j, (a, b, _, _) in enumerate(found)]


def star(
    n: int = 4,
    edges: int = 50,
    offset_from_centre: float = 1.2,
    span: float = 8.0,
    length: float = 11.5,
    width: float = 0.24,
    thickness: float = 0.015,
    twist: tuple[float, float] = (-20.0, 10.0),
    offset: float = 0.06,
    orders: str = "alternate",
) -> Design:
    """``n`` chords 180°/n apart, each ``offset_from_centre`` from the centre (tangent
    to that circle, as the trefoil's), ``span`` long: each pair that crosses between its
    supports is an overlap (for n ≥ 6 the chords 180°/n apart meet only there). The order
    at a crossing alternates with the pair's indices (``orders="alternate"``) or is the
    lower index over (``"first"``, not a weave: one panel over all the others)."""
    panels: list[dict[str, Any]] = []
    for k in range(n):
        a = np.radians(90.0 + 180.0 * k / n)
        u, nrm = np.array([np.cos(a), np.sin(a), 0.0]), np.array([np.sin(a), -np.cos(a), 0.0])
        p0, p1 = offset_from_centre * nrm - u * span / 2, offset_from_centre * nrm + u * span / 2
        panels.append({
            "name": f"S{k}", "length": length, "width": width, "thickness": thickness,
            "start": [round(float(v), 4) for v in p0], "end": [round(float(v), 4) for v in p1],
            "edges": edges, "twist_deg": list(twist),
        })
    crossings = []
    for i in range(n):
        for j in range(i + 1, n):
            a0, a1, b0, b1 = (np.asarray(panels[k][e][:2]) for k in (i, j) for e in ("start", "end"))
            t, s = np.linalg.solve(np.array([a1 - a0, b0 - b1]).T, b0 - a0)
            if not (0.0 < t < 1.0 and 0.0 < s < 1.0):
                continue  # these two chords cross beyond their supports: they only meet there
            over = orders == "first" or (i + j) % 2 == 0
            crossings.append((f"S{i}", f"S{j}", offset) if over else (f"S{j}", f"S{i}", offset))
    return _crossings(panels, crossings, f"star-{n}")


def _crossings(
    panels: list[dict[str, Any]], crossings: list[tuple[str, str, float]], name: str, at: str = "closest"
) -> Design:
    return from_dict(
        {"name": name, "material": MATERIAL, "panels": panels, "overlaps": _handles(panels, crossings, at)}
    )
