"""The three rod stages (paper §2.2) as constrained minimisations solved by IPOPT.

One :class:`Assembly` holds one ``RodSystem`` for the whole run, so the reference
twists (and with them multi-turn twists) carry over from stage to stage; between
stages the frames are re-anchored and the constraint rows replaced.

* Stage I  — pinned–pinned planar elastica: ends fixed, end edges kept in the
  vertical plane of the supports (normal n0), all edges at their rest length.
* Stage II — twisted elastica: ends clamped at the end vertices (vertices 0 and n are
  bounds; a second-order clamp term of the kernel holds the end edges' frames to a
  clamp frame in the Stage I plane at Stage I's end tangent), the clamp frames turned
  by the design's twists.
* Stage III — interlacing: Stage II's clamps plus one coupling per overlap.
"""

from __future__ import annotations

import itertools
import math
import sys
import time
from collections.abc import Callable
from dataclasses import dataclass, replace
from typing import Any

import numpy as np

from . import _core, nlp
from .design import Design, Panel
from .errors import DesignError, Interrupted, SolveError
from .interrupt import stop_reason
from .result import PanelState, StageResult

Progress = Callable[[dict[str, Any]], None]

# Newton steps with the kernel's exact Hessian by default: the paper's L-BFGS stalls
# on panels whose strong axis is (w/t)² = 256 times stiffer than the weak one; it
# stays available (hessian_approximation=limited-memory).
DEFAULT_IPOPT: dict[str, Any] = {
    "hessian_approximation": "exact",
    "tol": 1e-8,  # on forces relative to the Euler force scale (see ipopt_solve)
    "acceptable_tol": 1e-6,
    # Where tol sits on the round-off floor of the forces (the trefoil at 120 edges, the
    # pentafoil at 60 and 120: 1.1e-8 at iteration 4-6), IPOPT took 12 more steps of
    # ~1e-15 before its 15 acceptable iterations ran out. Two acceptable iterations in
    # which the energy changes by less than 1e-12 (relative) say the same: 18 -> 6
    # iterations there, the energies the same to 12 digits (docs/rod-speed.md).
    "acceptable_iter": 2,
    "acceptable_obj_change_tol": 1e-12,
    "constr_viol_tol": 1e-10,
    "max_iter": 5000,
    "mu_strategy": "adaptive",
    # No MUMPS scaling (Ipopt's default 77 has MUMPS compute one at every factorization):
    # the same iterates and energies on the case studies, ~15-20 % less IPOPT time
    # (docs/rod-speed.md).
    "mumps_scaling": 0,
    # Iterative refinement only where a solve's residual asks for it (Ipopt refines at
    # least once by default): the same energies to 12 digits and iterations (476 against
    # 477 over the case studies at 0.5/1/2x edges), 8-10 % less CPU on the pentafoil and
    # the gridshell (docs/rod-speed.md).
    "min_refinement_steps": 0,
    # MUMPS's workspace at 2x its estimate instead of Ipopt's 11x (1000 %): in a fresh
    # process glibc gave a workspace that large back after every factorisation and its
    # pages faulted in again (17 700 page faults per gridshell run against 2 700;
    # trefoil 590 against 320).
    # The same factorisations and bitwise the same iterates on the case studies; where
    # MUMPS runs short it says so and Ipopt doubles the percentage and refactorises
    # (docs/rod-speed.md).
    "mumps_mem_percent": 100,
    # The first Hessian perturbation IPOPT tries when the KKT matrix has the wrong
    # inertia (Ipopt's default 1e-4, then x100 until enough). With the energy in Euler
    # units (obj_scaling_factor) a solve's first perturbation was 1 or more on 74 of 75
    # designs measured (1 in Stage I, 1-100 in Stage II, 1e6 in the gridshell's Stage III),
    # so 1e-4 and 1e-2 were two factorisations spent to reach it. From 1 the ladder
    # reaches the same values (1e-4 x 100^k is exact): those 74 bitwise the same, the
    # other 1e-13 apart; trefoil 27 -> 23 factorisations a run (docs/rod-speed.md).
    "first_hessian_perturbation": 1.0,
    # The KKT systems are solved by this project's LDLᵀ (crates/kkt), which IPOPT loads
    # as "pardiso" where the extension carries that library's name (Linux): the same
    # equilibria as MUMPS on 83 of 84 designs measured (the 84th, the 3 x 3 basket at 20
    # edges, lands where MUMPS lands with another pivot tolerance), 2-2.4x less CPU in
    # the rod stages. `linear_solver mumps` selects Debian's MUMPS (docs/rod-speed.md).
    "linear_solver": "pardiso" if sys.platform.startswith("linux") else "mumps",
    "print_level": 0,
    "sb": "yes",
}
# IPOPT's status for an option it refuses, e.g. a linear solver it cannot load.
INVALID_OPTION = -12
# Under hessian_approximation=limited-memory these replace DEFAULT_IPOPT's tolerances
# unless given. L-BFGS on twisted panels (strong axis 256× the weak one) stalls at a
# scaled dual infeasibility of ~1e-4: its steps then change the energy by less than
# its round-off, the line search fails and IPOPT's restoration phase, started at a
# feasible point, fails too (status −2, the pair of tests/conftest.py in Stage I at 30
# edges and in Stage II at 12). With these it ends within 1e-6 of the exact path's
# energies in hundreds to thousands of iterations (tests/test_stages.py).
# Without second-order corrections (max_soc 0, as STAGE_TWO_IPOPT) its Stage III with a
# vertical coupling no longer ends in restoration failure (the pair of tests/conftest.py
# at 12 edges), and it takes 7-33 % fewer iterations with stacked, vertical and proximity
# couplings at 8 and 12 edges (docs/rod-speed.md).
LIMITED_MEMORY_IPOPT: dict[str, Any] = {"tol": 1e-5, "acceptable_tol": 1e-4, "max_iter": 20000, "max_soc": 0}
# Stage II (only edge-length rows, the twist in the clamps) without second-order
# corrections: on the trefoil a corrected step was accepted for its lower infeasibility
# while the energy rose from 0.77 to 41 kJ, and 10 more iterations came back down. Over
# the four case studies at 0.5-2x their edges, the Fig. 2 elastica and the woven designs
# the Stage II energies are the same to 9 digits and the iterations 22 -> 10 (trefoil),
# 23 -> 19 (gridshell), 45 -> 42 and 28 -> 18 (Fig. 2), 252 -> 214 over the 20 case
# study variants (one 24 -> 26). In Stage III it moves the gridshell to another
# equilibrium (14 633 J against 14 443 J), so it stays the default there.
STAGE_TWO_IPOPT: dict[str, Any] = {"max_soc": 0}
# Stage II turns the end frames at most this much per continuation step. 30° before:
# 90° halves Stage II's iterations (gridshell 20 → 10, pentafoil 8 → 4; a single
# panel turned 90°/90°, 90°/−90°, 180°/0°, 120°/60°, −90°/45°: 17/19/75/23/21 → 10/13/38/21/12)
# on the same equilibria (energies and apex to 6–10 digits; docs/rod-speed.md).
TWIST_STEP = math.radians(90.0)
# A failed solve is continued, re-anchored, when a tangent turned this far from its source.
REANCHOR_ANGLE = math.radians(60.0)
MAX_REANCHORS = 4


def circular_arc(panel: Panel) -> np.ndarray:
    """Vertices of an upward circular arc of the panel's length through its supports:
    the Stage I start, so the buckling direction is chosen, not left to round-off."""
    ratio = panel.length / panel.span
    lo, hi = 1e-9, math.pi - 1e-12
    for _ in range(200):  # φ / sin φ = L / s, increasing on (0, π)
        mid = 0.5 * (lo + hi)
        bracket = (mid, hi) if mid / math.sin(mid) < ratio else (lo, mid)
        if bracket == (lo, hi):  # a fixed point (after ~55 halvings): the rest change nothing
            break
        lo, hi = bracket
    phi = 0.5 * (lo + hi)
    radius = panel.span / (2 * math.sin(phi))
    mid = 0.5 * (np.asarray(panel.start, float) + np.asarray(panel.end, float))
    up, chord = panel.up, panel.chord  # properties that compute cross products
    centre = mid - up * radius * math.cos(phi)
    psi = np.linspace(-phi, phi, panel.edges + 1)
    pts = centre + radius * (np.outer(np.sin(psi), chord) + np.outer(np.cos(psi), up))
    pts[0], pts[-1] = panel.start, panel.end
    return pts


def vertex_weights(panel: Panel) -> np.ndarray:
    """Self-weight lumped to vertices (N, downward)."""
    w = panel.weight / panel.edges
    loads = np.zeros((panel.edges + 1, 3))
    loads[:, 2] = -w
    loads[[0, -1], 2] = -w / 2
    return loads


def wrap(a: float) -> float:
    """An angle folded into (−π, π]."""
    return math.atan2(math.sin(a), math.cos(a))


@dataclass
class ClampFrame:
    """A clamp at an end vertex: unit tangent d (along the panel, start → end), unit
    reference director r ⟂ d, material angle φ (m1 = cos φ r + sin φ d × r)."""

    tangent: np.ndarray
    director: np.ndarray
    angle: float


def transport(a: np.ndarray, b: np.ndarray, v: np.ndarray) -> np.ndarray:
    """Parallel transport P(a → b) v between unit vectors (a·b ≠ −1)."""
    k, c = cross3(a, b), float(a @ b)
    return np.asarray(v * c + cross3(k, v) + k * (k @ v) / (1 + c))


def cross3(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """a × b of two 3-vectors (np.cross costs ~20 µs a call in its axis handling)."""
    return np.array([a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0]])


@dataclass
class Coupling:
    index: int  # into design.overlaps
    over: int
    over_point: tuple[int, float]  # (edge, s): the point s along edge, see point_weights
    under: int
    under_point: tuple[int, float]
    rows: tuple[int, int] = (0, 0)

    @property
    def over_vertex(self) -> int:
        """The vertex nearest the over point."""
        return nearest_vertex(self.over_point)

    @property
    def under_vertex(self) -> int:
        return nearest_vertex(self.under_point)


def nearest_vertex(point: tuple[int, float]) -> int:
    return point[0] + (1 if point[1] >= 0.5 else 0)


def vertex_tangents(verts: np.ndarray) -> np.ndarray:
    """Unit tangent at each vertex of a polyline: the bisector of its two edges' unit
    tangents (the end vertices take their edge's)."""
    e = np.diff(verts, axis=0)
    e /= np.linalg.norm(e, axis=1)[:, None]
    t = np.empty_like(verts)
    t[0], t[-1] = e[0], e[-1]
    t[1:-1] = e[:-1] + e[1:]
    return t / np.linalg.norm(t, axis=1)[:, None]


def nearest_point(
    verts: np.ndarray, q: np.ndarray, first: int, last: int, tangents: np.ndarray | None = None
) -> tuple[int, float, float]:
    """(edge, s, distance) of the foot of q on the polyline verts[first..last]: the point
    (1 − s) x_e + s x_{e+1} where q − x is normal to the tangent interpolated linearly
    between the two vertices' tangents. Unlike the closest point of the polyline, which
    sticks to a vertex for every q in a wedge of the vertex's turning angle φ (an error
    of d·φ along the panel for a handle d away: first order in the edge length), the
    foot moves continuously with q and is off the smooth curve's by O(h²).
    ``tangents``: ``vertex_tangents(verts)``, when the caller has them."""
    a, b = verts[first:last], verts[first + 1 : last + 1]
    tv = (vertex_tangents(verts) if tangents is None else tangents)[first : last + 1]
    ta, dt = tv[:-1], tv[1:] - tv[:-1]
    e, r = b - a, q - a
    dot = lambda u, v: np.einsum("ij,ij->i", u, v)  # noqa: E731
    # (r − s e)·(ta + s dt) = 0  ⇔  A s² + B s + C = 0
    A, B, C = -dot(e, dt), dot(r, dt) - dot(e, ta), dot(r, ta)
    disc = np.sqrt(np.maximum(B * B - 4 * A * C, 0.0))
    with np.errstate(divide="ignore", invalid="ignore"):
        linear = np.abs(A) <= 1e-12 * np.abs(B)
        s1 = np.where(linear, -C / B, (-B - disc) / (2 * A))
        s2 = np.where(linear, np.nan, (-B + disc) / (2 * A))
    edges = np.arange(len(e))
    cand_e = np.concatenate([edges, edges, [0, len(e) - 1]])
    cand_s = np.concatenate([s1, s2, [0.0, 1.0]])
    ok = np.isfinite(cand_s) & (cand_s >= 0.0) & (cand_s <= 1.0)
    cand_e, cand_s = cand_e[ok], cand_s[ok]
    d = np.linalg.norm(a[cand_e] + cand_s[:, None] * e[cand_e] - q, axis=1)
    k = int(np.argmin(d))
    return first + int(cand_e[k]), float(cand_s[k]), float(d[k])


def point_weights(n: int, edge: int, s: float) -> list[tuple[int, float]]:
    """(vertex, weight) of the point at fraction s along ``edge`` of a polyline of n
    equal edges: on the cubic through the vertices edge−1 … edge+2 (one fewer at an
    end edge), as the rod's couplings place it (crates/rod, ``point_weights``)."""
    first = min(max(edge - 1, 0), max(n - 3, 0))
    nodes = range(first, min(first + 3, n) + 1)
    t = s + (edge - first)
    out = []
    for v in nodes:
        w = 1.0
        for u in nodes:
            if u != v:
                w *= (t - (u - first)) / (v - u)
        if w != 0.0:
            out.append((v, w))
    return out


def point_position(verts: np.ndarray, point: tuple[int, float]) -> np.ndarray:
    """The coupled point (edge, s) of a centreline: see ``point_weights``."""
    e, s = point
    return sum((w * verts[v] for v, w in point_weights(len(verts) - 1, e, s)), np.zeros(3))


def coupling_normal(m2: np.ndarray, point: tuple[int, float]) -> np.ndarray:
    """The over panel's unit normal at a coupled point (edge, s), given its edges' m₂
    (one row per edge): the m₂ of the two edges whose midpoints bracket the point,
    blended linearly along the panel and normalised, as the rod's stacked coupling
    holds it (crates/rod, ``normal_stencil``)."""
    n = len(m2)
    if n < 2:
        return np.asarray(m2[0], float)
    sigma = point[0] + point[1] - 0.5
    j = min(int(np.floor(max(sigma, 0.0))), n - 2)
    a = min(max(sigma - j, 0.0), 1.0)
    m = (1.0 - a) * np.asarray(m2[j], float) + a * np.asarray(m2[j + 1], float)
    return m / np.linalg.norm(m)


def overlap_point(ov: dict[str, Any], role: str, edges: int) -> tuple[int, float]:
    """(edge, s) of a Stage III overlap report's coupled point of ``role`` ("over" or
    "under"): its ``over_point``/``under_point``, or for a result written before those,
    its ``*_vertex`` as a point."""
    if f"{role}_point" in ov:
        e, s = ov[f"{role}_point"]
        return int(e), float(s)
    v = int(ov[f"{role}_vertex"])
    return (v, 0.0) if v < edges else (edges - 1, 1.0)


def check_crossing_triangles(design: Design, couplings: list[Coupling]) -> None:
    """Refuses (DesignError, every conflict named) three panels coupled pairwise whose
    three couplings lie so close along the panels that no shape can hold them.

    Around such a triangle (a with b, b with c, c with a) the coupling vectors ±dᵢ·mᵢ add
    up to the chords of the panels between their two coupled points, each at most the
    arc ℓ between the points. With the panels' normals parallel where they are stacked
    (vertical couplings: the z components alone), |Σ ±dᵢ| > Σ ℓ cannot be met: three
    panels crossing at one place in the order X > Y > Z need d_XZ = d_XY + d_YZ there,
    and a cyclic order (X > Y > Z > X, Σ ±dᵢ = Σ dᵢ) cannot be stacked at all. Such
    designs ran IPOPT to its iteration limit or to local infeasibility
    (docs/rod-accuracy.md). Proximity couplings (|v| = d, no side) are left out."""
    pair: dict[frozenset[int], list[Coupling]] = {}
    for cp in couplings:
        if design.overlaps[cp.index].kind != "proximity":
            pair.setdefault(frozenset((cp.over, cp.under)), []).append(cp)
    panels = design.panels

    def arc(k: int, cp: Coupling) -> float:
        e, s = cp.over_point if cp.over == k else cp.under_point
        return (e + s) * panels[k].edge_length

    def named(cp: Coupling) -> str:
        o = design.overlaps[cp.index]
        return f"overlaps[{cp.index}] ({o.over} over {o.under})"

    near: dict[int, set[int]] = {}
    for key in pair:
        i, j = sorted(key)
        near.setdefault(i, set()).add(j)
        near.setdefault(j, set()).add(i)
    errors: list[tuple[str, str]] = []
    for key in pair:
        a, b = sorted(key)
        for c in sorted(k for k in near[a] & near[b] if k > b):
            for x, y, z in itertools.product(pair[key], pair[frozenset((b, c))], pair[frozenset((c, a))]):
                # Walk a -> b -> c -> a: +d where the panel the walk leaves is the over one.
                walk = ((x, a), (y, b), (z, c))
                signs = [1 if w.over == k else -1 for w, k in walk]
                rise = sum(sg * design.overlaps[w.index].offset for sg, (w, _) in zip(signs, walk, strict=True))
                sides = (abs(arc(a, x) - arc(a, z)), abs(arc(b, x) - arc(b, y)), abs(arc(c, y) - arc(c, z)))
                length = sum(sides)
                if abs(rise) <= length:
                    continue
                cyclic = abs(sum(signs)) == 3
                top = " > ".join(panels[k].name for k in ((a, b, c, a) if signs[0] > 0 else (a, c, b, a)))
                why = (
                    f"their order is cyclic ({top}): no three panels stacked at one place can have it"
                    if cyclic
                    else "where three panels cross at one place in the order X > Y > Z, the offset of X "
                    "over Z must be the sum of the other two"
                )
                errors.append((
                    f"overlaps[{x.index}]",
                    f"{named(x)}, {named(y)}, {named(z)}: the three crossings lie {sides[0]:.3f} / "
                    f"{sides[1]:.3f} / {sides[2]:.3f} m apart along "
                    + " / ".join(panels[k].name for k in (a, b, c))
                    + f" ({length:.3f} m in all), less than the {abs(rise) * 1000:.1f} mm by which their "
                    f"offsets fail to add up around them: {why}. Change the order or the offsets, or "
                    "move the crossings apart",
                ))
    if errors:
        raise DesignError(errors[0][0], errors[0][1], errors=errors)


class Assembly:
    """All panels of a design as one rod system over one variable vector."""

    def __init__(self, design: Design):
        self.design = design
        self.system = _core.RodSystem()
        # Panel.n0 is a property with a cross product (~30 µs): once per panel.
        self.n0 = [p.n0 for p in design.panels]
        for p, n0 in zip(design.panels, self.n0, strict=True):
            b11, b22, beta, _ = _core.section_stiffness(
                p.material.E, p.material.nu, p.width, p.thickness, p.material.torsion
            )
            self.system.add_rod(
                circular_arc(p),
                np.zeros(p.edges),
                np.tile(n0, (p.edges, 1)),
                np.full(p.edges, p.edge_length),
                b11,
                b22,
                beta,
                vertex_loads=vertex_weights(p) if design.gravity else None,
            )
        self.x = self.system.initial_x()
        self.couplings: list[Coupling] = []
        # Constraint rows that are part of a support (Stage I's end-edge planes), by
        # (panel, "start" | "end"): their forces belong to that support's reaction.
        self.support_rows: dict[tuple[int, str], list[int]] = {}
        # Clamp frames by (panel, "start" | "end"): Stage I's end frames (no twist), the
        # ones applied now, and where Stage II's twist continuation starts from.
        self.base_clamps: dict[tuple[int, str], ClampFrame] | None = None
        self.clamps: dict[tuple[int, str], ClampFrame] = {}
        self.clamp_start: dict[tuple[int, str], float] = {}
        # Constraint row ranges by what they hold (("edges", k), ("coupling", j)), and the
        # multipliers of the last solve by the same keys: a later solve starts from them.
        self.row_keys: list[tuple[tuple[str, int], tuple[int, int]]] = []
        self.multipliers: dict[tuple[str, int], np.ndarray] = {}

    def vertices(self, x: np.ndarray, k: int) -> np.ndarray:
        n = self.system.n_edges(k)
        o = self.system.rod_offset(k)
        return x[o : o + 3 * (n + 1)].reshape(n + 1, 3)

    def thetas(self, x: np.ndarray, k: int) -> np.ndarray:
        n = self.system.n_edges(k)
        o = self.system.theta_index(k, 0)
        return x[o : o + n]

    def theta_vars(self) -> np.ndarray:
        return np.concatenate(
            [self.system.theta_index(k, 0) + np.arange(p.edges) for k, p in enumerate(self.design.panels)]
        )

    def position_vars(self, k: int, vertex: int) -> list[int]:
        i = self.system.position_index(k, vertex)
        return [i, i + 1, i + 2]

    # -- stage set-ups: bounds and constraint rows ---------------------------------

    def _bounds(self, fixed_vertices: Callable[[int], list[int]], fixed_theta: dict[int, float]):
        lb = np.full(self.system.n_vars, -np.inf)
        ub = np.full(self.system.n_vars, np.inf)
        fixed: list[int] = []
        for k in range(len(self.design.panels)):
            for v in fixed_vertices(k):
                fixed += self.position_vars(k, v)
        fixed_idx = np.array(fixed, dtype=int)
        lb[fixed_idx] = ub[fixed_idx] = self.x[fixed_idx]
        for i, value in fixed_theta.items():
            lb[i] = ub[i] = value
        return lb, ub

    def setup_stage_one(self):
        s = self.system
        s.clear_constraints()
        s.clear_clamps()
        self.support_rows = {}
        self.row_keys, self.multipliers = [], {}
        self.base_clamps, self.clamps, self.clamp_start = None, {}, {}
        for k, p in enumerate(self.design.panels):
            n = p.edges
            self.row_keys.append((("edges", k), s.add_edge_lengths(k, 0, n)))
            n0 = self.n0[k].tolist()
            self.support_rows[k, "start"] = [s.add_plane(k, 0, 1, n0)]
            self.support_rows[k, "end"] = [s.add_plane(k, n, n - 1, n0)]
        return self._bounds(lambda k: [0, self.design.panels[k].edges], {})

    def end_clamps(
        self, x: np.ndarray, k: int, tangents: tuple[np.ndarray, np.ndarray] | None = None
    ) -> dict[str, ClampFrame]:
        """Panel k's clamp frames without twist, from the Stage I shape x: at each end
        vertex the tangent there to second order (the first two edges' tangents
        extrapolated half an edge, in the Stage I plane), unless ``tangents`` gives
        (start, end); the end edge's reference director transported to it; the angle of
        n0 in that frame (the end edge's own whole turns kept)."""
        p = self.design.panels[k]
        f = self.system.frames(x, k)
        t, d1 = np.asarray(f["tangents"]), np.asarray(f["d1"])
        th = self.thetas(x, k)
        n0 = self.n0[k]
        out = {}
        for end, e, inner in (("start", 0, 1), ("end", p.edges - 1, p.edges - 2)):
            if tangents is None:
                d = 1.5 * t[e] - 0.5 * t[inner]
                d = d - (d @ n0) * n0
            else:
                d = np.asarray(tangents[0 if end == "start" else 1], float)
            d = d / np.linalg.norm(d)
            r = transport(t[e], d, d1[e])
            r = r - (r @ d) * d
            r = r / np.linalg.norm(r)
            phi = math.atan2(n0 @ cross3(d, r), n0 @ r)
            out[end] = ClampFrame(d, r, th[e] + wrap(phi - th[e]))
        return out

    def apply_clamps(self, fraction: float = 1.0) -> None:
        """Puts the clamps into the system, their angles ``fraction`` of the way from
        ``clamp_start`` to ``clamps`` (Stage II's twist continuation)."""
        for (k, end), c in self.clamps.items():
            a0 = self.clamp_start.get((k, end), c.angle)
            angle = a0 + (c.angle - a0) * fraction
            self.system.add_clamp(k, end, c.tangent.tolist(), c.director.tolist(), angle)

    def setup_clamped(self, twist: bool, tangents: dict[int, tuple[np.ndarray, np.ndarray]] | None = None):
        """Stage II/III: the end vertices fixed, every edge at its rest length, the ends
        clamped (second order, at the end vertex) in Stage I's frames turned by the
        design's twists. Stage II computes the clamps (from ``self.x``, Stage I's shape,
        the first time; ``tangents`` per panel overrides the clamp tangents); Stage III
        keeps Stage II's."""
        s = self.system
        s.clear_constraints()
        self.support_rows = {}
        self.row_keys = []
        if twist:
            if self.base_clamps is None or tangents is not None:
                self.base_clamps = {}
                for k in range(len(self.design.panels)):
                    tk = None if tangents is None else tangents.get(k)
                    for end, c in self.end_clamps(self.x, k, tk).items():
                        self.base_clamps[k, end] = c
            previous = self.clamps
            self.clamps, self.clamp_start = {}, {}
            for (k, end), c in self.base_clamps.items():
                tw = self.design.panels[k].twist_rad[0 if end == "start" else 1]
                self.clamps[k, end] = ClampFrame(c.tangent, c.director, c.angle + tw)
                # A re-solve (the viewer) turns on from the twists it had.
                self.clamp_start[k, end] = previous[k, end].angle if (k, end) in previous else c.angle
        # Clamps before rows: the Hessian pattern then ends with the rows, and the next
        # clear_constraints cuts them off instead of rebuilding the pattern (~0.4 ms).
        self.apply_clamps()
        for k, p in enumerate(self.design.panels):
            self.row_keys.append((("edges", k), s.add_edge_lengths(k, 0, p.edges)))
        return self._bounds(lambda k: [0, self.design.panels[k].edges], {})

    def find_couplings(self, x: np.ndarray) -> list[Coupling]:
        """The point of each panel's free centreline (vertices 2..n−2) nearest each
        overlap's handle, anywhere along an edge: the coupling then does not depend
        on where the vertices happen to fall."""
        out = []
        tangents: dict[int, np.ndarray] = {}
        for j, o in enumerate(self.design.overlaps):
            idx: list[Any] = []
            for role in ("over", "under"):
                k = self.design.panel_index(getattr(o, role))
                p = self.design.panels[k]
                verts = self.vertices(x, k)
                n = len(verts) - 1
                if k not in tangents:
                    tangents[k] = vertex_tangents(verts)
                edge, t, dist = nearest_point(verts, np.asarray(o.handle, float), 2, n - 2, tangents[k])
                if (edge, t) in ((2, 0.0), (n - 3, 1.0)):
                    # The foot lies on a clamped end: the nearest free point is then the
                    # free part's first vertex, two edges from the support at any edge
                    # count, and the connector kinks the panel more as the edges grow (a
                    # star of six chords, two of which only meet at their supports: Stage
                    # III 8.4 / 11.5 / 19.7 / 28.1 kJ at 30 / 50 / 80 / 100 edges).
                    end = "start" if edge == 2 else "end"
                    raise DesignError(
                        f"overlaps[{j}].handle",
                        f"{list(o.handle)} is nearest panel {p.name!r} at its clamped {end}: a connector "
                        f"held next to the support kinks the panel more the more edges it has. Move the "
                        f"handle along the panel, or leave this overlap out if {o.over!r} and "
                        f"{o.under!r} only meet at their supports",
                        list(o.handle),
                    )
                allowed = self.design.handle_tolerance * p.length
                if dist > allowed:
                    at = point_position(verts, (edge, t))
                    raise DesignError(
                        f"overlaps[{j}].handle",
                        f"{list(o.handle)} is {dist:.3f} m from panel {p.name!r} (nearest point of "
                        f"its free centreline in the Stage II shape at {np.round(at, 3).tolist()}); "
                        f"allowed: handle_tolerance × length = {self.design.handle_tolerance} × "
                        f"{p.length} m = {allowed:.3f} m",
                        list(o.handle),
                    )
                idx += [k, (edge, t)]
            out.append(Coupling(j, idx[0], idx[1], idx[2], idx[3]))
        for a in range(len(out)):
            for b in range(a):
                ca, cb = out[a], out[b]
                pa = {(ca.over, *ca.over_point), (ca.under, *ca.under_point)}
                pb = {(cb.over, *cb.over_point), (cb.under, *cb.under_point)}
                if pa == pb:
                    raise DesignError(
                        f"overlaps[{a}].handle",
                        f"couples the same two points as overlaps[{b}]: move one handle",
                        list(self.design.overlaps[a].handle),
                    )
        return out

    def setup_stage_three(self):
        lb, ub = self.setup_clamped(twist=False)
        self.couplings = self.find_couplings(self.x)
        check_crossing_triangles(self.design, self.couplings)
        self.part_coincident_points(lb, ub)
        for c in self.couplings:
            o = self.design.overlaps[c.index]
            c.rows = self.system.add_overlap_at(
                o.kind, c.over, *c.over_point, c.under, *c.under_point, o.offset
            )
            self.row_keys.append((("coupling", c.index), c.rows))
        return lb, ub

    def part_coincident_points(self, lb: np.ndarray, ub: np.ndarray) -> None:
        """Moves, in Stage III's start, the under panel of each proximity coupling whose
        two points coincide there by the offset along the over panel's normal (a bump
        over the free vertices within two edges of the point). The row |v|² = d² has no
        gradient at v = 0: two equal arches crossing at their apex, so coupled, ended in
        IPOPT's "locally infeasible" at once."""
        for c in self.couplings:
            o = self.design.overlaps[c.index]
            if o.kind != "proximity":
                continue
            under = self.vertices(self.x, c.under)
            gap = point_position(self.vertices(self.x, c.over), c.over_point) - point_position(under, c.under_point)
            if np.linalg.norm(gap) > 1e-6 * o.offset:
                continue
            m2 = self.system.frames(self.x, c.over)["m2"]
            shift = -o.offset * coupling_normal(m2, c.over_point)
            at = c.under_point[0] + c.under_point[1]  # in edges along the under panel
            for v in range(len(under)):
                bump = max(0.0, 1.0 - abs(v - at) / 2.0)
                idx = self.position_vars(c.under, v)
                if bump > 0.0 and np.all(lb[idx] < ub[idx]):
                    self.x[idx] += bump * shift

    def start_multipliers(self) -> np.ndarray | None:
        """Multipliers for the current rows from the last solve's, by row key (0 for a
        row it did not have); None when there are none, or when the recorded row ranges
        are not the system's rows (a caller edited the rows directly)."""
        ends = [hi for _, (_, hi) in self.row_keys]
        tiled = bool(ends) and ends[-1] == self.system.n_constraints and all(
            lo == prev for (_, (lo, _)), prev in zip(self.row_keys, [0, *ends[:-1]], strict=True)
        )
        if not (self.multipliers and tiled):
            return None
        mult = np.zeros(self.system.n_constraints)
        for key, (lo, hi) in self.row_keys:
            m = self.multipliers.get(key)
            if m is not None and len(m) == hi - lo:
                mult[lo:hi] = m
        return mult

    # -- outcome ---------------------------------------------------------------------

    def stage_result(self, name: str, x, mult_g, lb, ub, ipopt_info) -> StageResult:
        s = self.system
        # Sources at the current tangents: a generalised force on θₑ is then a moment
        # about tₑ alone (no finite-transport share), which the wrenches below assume.
        s.reanchor(x)
        grad = s.gradient(x)
        rows, cols = s.jacobian_structure()
        jac = s.jacobian(x)
        mult_g = np.zeros(s.n_constraints) if mult_g is None else np.asarray(mult_g)
        # Support force on the rod at a fixed variable: F = ∇E + Jᵀλ (Ipopt: L = f + λᵀg).
        residual = grad + np.bincount(cols, weights=jac * mult_g[rows], minlength=s.n_vars)
        g = s.constraints(x)
        viol = float(np.max(np.abs(g), initial=0.0))
        viol = max(viol, float(np.max(np.maximum(lb - x, 0), initial=0.0)))
        viol = max(viol, float(np.max(np.maximum(x - ub, 0), initial=0.0)))
        fixed = lb == ub
        clamp_grad = s.clamp_gradient(x) if s.n_clamps else np.zeros(s.n_vars)

        weighted = jac * mult_g[rows]

        def row_forces(row_ids: np.ndarray) -> np.ndarray:
            """−Jᵀλ of the given rows: the generalised forces they exert on the panels."""
            lo, hi = int(row_ids.min()), int(row_ids.max()) + 1
            # A coupling's or support's rows are one contiguous range (np.isin sorts).
            mask = (rows >= lo) & (rows < hi) if hi - lo == len(row_ids) else np.isin(rows, row_ids)
            return -np.bincount(cols[mask], weights=weighted[mask], minlength=s.n_vars)

        panels, reactions = [], []
        frames = [s.frames(x, k) for k in range(len(self.design.panels))]
        for k, p in enumerate(self.design.panels):
            f = frames[k]
            verts = self.vertices(x, k).copy()
            curv = f["curvature"]
            vl = f["voronoi_lengths"]
            # κ = 2ω / l̄ per unit length, the two corners averaged.
            kappa = np.stack([(curv[:, 0] + curv[:, 2]), (curv[:, 1] + curv[:, 3])], axis=1) / vl[:, None]
            panels.append(
                PanelState(
                    name=p.name,
                    vertices=verts,
                    theta=self.thetas(x, k).copy(),
                    m1=f["m1"],
                    m2=f["m2"],
                    curvature=kappa,
                    twist_rate=2 * f["twist"] / vl,
                    energy=s.rod_energy_terms(x, k),
                )
            )
            ends = {"start": ([0, 1], 0, p.start), "end": ([p.edges, p.edges - 1], p.edges - 1, p.end)}
            reactions.append(
                {
                    end: self._support(x, residual, clamp_grad, fixed, k, vs, e, point, row_forces, frames[k])
                    for end, (vs, e, point) in ends.items()
                }
            )
        overlaps = (
            [self._coupling_report(x, c, row_forces, frames) for c in self.couplings] if name == "III" else []
        )
        return StageResult(
            name=name,
            panels=panels,
            energy=s.energy_terms(x),
            max_constraint_violation=viol,
            ipopt=ipopt_info,
            reactions=reactions,
            overlaps=overlaps,
        )

    def wrench(
        self, x: np.ndarray, gen: np.ndarray, k: int, point: np.ndarray, frames: dict[str, Any]
    ) -> tuple[np.ndarray, np.ndarray]:
        """Net force and moment about ``point`` of the generalised forces ``gen`` on
        panel k: forces at its vertices, and on each θₑ a moment about tₑ (sources at
        the current tangents)."""
        n = self.system.n_edges(k)
        o = self.system.rod_offset(k)
        fv = gen[o : o + 3 * (n + 1)].reshape(n + 1, 3)
        ti = self.system.theta_index(k, 0)
        r = self.vertices(x, k) - np.asarray(point, float)
        # Σ r × f without np.cross (its axis handling costs more than the product here).
        moment = np.array(
            [
                r[:, 1] @ fv[:, 2] - r[:, 2] @ fv[:, 1],
                r[:, 2] @ fv[:, 0] - r[:, 0] @ fv[:, 2],
                r[:, 0] @ fv[:, 1] - r[:, 1] @ fv[:, 0],
            ]
        )
        moment += gen[ti : ti + n] @ np.asarray(frames["tangents"])
        return fv.sum(axis=0), moment

    def _support(
        self, x, residual, clamp_grad, fixed, k, verts, edge, point, row_forces, frames
    ) -> dict[str, list[float]]:
        """The wrench of one support on panel k: the bound forces at its fixed vertices
        (and end angle), the forces of its own constraint rows (Stage I's end-edge plane,
        which also acts on the free second vertex) and of its clamp term, −∇E_clamp on
        the end edge's ends and angle (the clamp's share of the bound force at the end
        vertex is in the residual, so it cancels there)."""
        gen = np.zeros(self.system.n_vars)
        idx = [i for v in verts for i in self.position_vars(k, v)] + [self.system.theta_index(k, edge)]
        gen[idx] = -clamp_grad[idx]
        idx = [i for i in idx if fixed[i]]
        gen[idx] += residual[idx]
        end = "start" if verts[0] == 0 else "end"
        own = self.support_rows.get((k, end), [])
        if own:
            gen += row_forces(np.asarray(own))
        force, moment = self.wrench(x, gen, k, point, frames)
        return {"force": force.tolist(), "moment": moment.tolist()}

    def _coupling_report(self, x, c: Coupling, row_forces, frames) -> dict[str, Any]:
        o = self.design.overlaps[c.index]
        po, pu = self.design.panels[c.over], self.design.panels[c.under]
        xo = point_position(self.vertices(x, c.over), c.over_point)
        xu = point_position(self.vertices(x, c.under), c.under_point)
        v = xo - xu
        dist = float(np.linalg.norm(v))
        # Every Jacobian term of the coupling's rows (both points' edge ends, and for
        # stacked the over edge's angle through m₂), summed per panel.
        gen = row_forces(np.arange(*c.rows))
        f_over, m_over = self.wrench(x, gen, c.over, xo, frames[c.over])
        f_under, m_under = self.wrench(x, gen, c.under, xu, frames[c.under])
        m2 = coupling_normal(np.asarray(frames[c.over]["m2"]), c.over_point)
        side = float(v @ (np.array([0.0, 0.0, 1.0]) if o.kind == "vertical" else m2))
        return {
            "over": o.over,
            "under": o.under,
            "kind": o.kind,
            # The coupled points, (edge, s): s along the edge, on the cubic through the
            # four vertices around it (point_weights) ...
            "over_point": [c.over_point[0], c.over_point[1]],
            "under_point": [c.under_point[0], c.under_point[1]],
            "over_position": xo.tolist(),
            "under_position": xu.tolist(),
            # ... and the vertices nearest them.
            "over_vertex": c.over_vertex,
            "under_vertex": c.under_vertex,
            "offset": o.offset,
            "distance": dist,
            "clearance": dist - 0.5 * (po.thickness + pu.thickness),
            "order_ok": bool(side > 0) if o.kind != "proximity" else True,
            # On the over panel (N), and its moment about the over point (N·m).
            "connector_force": f_over.tolist(),
            "connector_moment": m_over.tolist(),
            # On the under panel, moment about the under point.
            "connector_force_under": f_under.tolist(),
            "connector_moment_under": m_under.tolist(),
        }


class _Problem:
    """The IPOPT callback object over a RodSystem (nlp.solve times and guards it)."""

    def __init__(self, system, stage: str, progress: Progress | None):
        self.s = system
        self.stage = stage
        self.progress = progress
        self.rows, self.cols = system.jacobian_structure()
        self.hrows, self.hcols = system.hessian_structure()
        self.iterations = 0

    def objective(self, x):
        return self.s.energy(x)

    def gradient(self, x):
        return self.s.gradient(x)

    def constraints(self, x):
        return self.s.constraints(x)

    def jacobianstructure(self):
        return self.rows, self.cols

    def jacobian(self, x):
        return self.s.jacobian(x)

    def hessianstructure(self):
        return self.hrows, self.hcols

    def hessian(self, x, lagrange, obj_factor):
        # Exact, from the kernel (second-order dual numbers per stencil).
        return self.s.hessian_values(x, obj_factor, lagrange)

    def intermediate(
        self,
        alg_mod,
        iter_count,
        obj_value,
        inf_pr,
        inf_du,
        mu,
        d_norm,
        regularization_size,
        alpha_du,
        alpha_pr,
        ls_trials,
    ):
        self.iterations = iter_count
        if self.progress is not None:
            keep = self.progress(
                {
                    "stage": self.stage,
                    "iteration": iter_count,
                    "objective": obj_value,
                    "infeasibility": inf_pr,
                    "dual_infeasibility": inf_du,
                }
            )
            return keep is not False
        return True


# The strong-to-weak stiffness ratio B11/B22 = (w/t)² the default tolerances were set
# for (w/t = 16, the trefoil's and the gridshell's panels).
TOL_REFERENCE_RATIO = 256.0


def tol_floor(design: Design) -> float:
    """The factor (≥ 1) on IPOPT's tolerances for ``design``: its largest B11/B22 over
    TOL_REFERENCE_RATIO. The strong-axis curvature of a bent panel is a small difference
    of large numbers, and B11 multiplies its round-off: a panel whose plane is not
    aligned with an axis had a scaled dual infeasibility that stalled at 1.7e-9, 4.7e-8,
    1.6e-7, 4.4e-7 and 1.2e-6 at w/t = 16, 48, 80, 120 and 240 (the trefoil's P2 in
    Stage I, 0.24 m wide), so at w/t = 240 no iterate met tol = 1e-8 nor the acceptable
    1e-6, and Stage I ran out of iterations at an energy constant to 16 digits."""
    ratio = 1.0
    for p in design.panels:
        b11, b22, _, _ = _core.section_stiffness(p.material.E, p.material.nu, p.width, p.thickness)
        ratio = max(ratio, b11 / b22)
    return max(1.0, ratio / TOL_REFERENCE_RATIO)


def ipopt_solve(
    asm: Assembly, stage: str, lb, ub, options: dict[str, Any] | None, progress: Progress | None
) -> StageResult:
    """Solves one stage from ``asm.x``; a failed solve whose frames turned far from
    their sources is continued from its last iterate with re-anchored frames."""
    opts = dict(DEFAULT_IPOPT)
    # Scale the energy so that its gradient is in units of the panels' Euler force
    # B22/L²: IPOPT's absolute tolerances then mean the same for any section and size.
    euler = max(
        _core.section_stiffness(p.material.E, p.material.nu, p.width, p.thickness)[1] / p.length**2
        for p in asm.design.panels
    )
    opts["obj_scaling_factor"] = 1.0 / euler
    if stage == "II":
        opts.update(STAGE_TWO_IPOPT)
    if (options or {}).get("hessian_approximation") == "limited-memory":
        opts.update(LIMITED_MEMORY_IPOPT)
    # The forces' round-off floor in Euler units grows with the strong axis's share of
    # the stiffness, B11/B22 = (w/t)²: the tolerances were set for w/t = 16 and are
    # widened by that ratio for thinner panels (tol_floor).
    floor = tol_floor(asm.design)
    opts["tol"] *= floor
    opts["acceptable_tol"] *= floor
    opts.update(options or {})
    s = asm.system
    total = {
        "iterations": 0,
        "seconds": 0.0,
        "kernel_seconds": 0.0,  # objective, gradient, constraints, Jacobian (Rust, through the handle)
        "hessian_seconds": 0.0,  # exact Hessian (Rust, through the handle)
        "evaluations": 0,
        "solves": 0,
    }
    x = np.clip(asm.x, lb, ub)
    zeros = np.zeros(s.n_constraints)
    # Stages II and III start from the last solve's multipliers of the rows they keep
    # (the edge lengths; a new coupling's are 0), not IPOPT's least-squares estimate:
    # one factorisation less per solve and the trefoil's Stage II 10 -> 8 iterations,
    # the same energies to 1e-11 over the case studies at 0.5-2x edges (docs/rod-speed.md).
    mult0 = asm.start_multipliers() if stage != "I" else None
    if mult0 is not None:
        opts.setdefault("warm_start_init_point", "yes")
    for attempt in range(MAX_REANCHORS + 1):
        s.reanchor(x)
        prob = _Problem(s, stage, progress)
        out = nlp.solve(prob, x, lb, ub, zeros, zeros, opts, stage=stage, progress=progress, mult_g0=mult0)
        if out.status == INVALID_OPTION and _default_solver_refused(opts, options):
            opts["linear_solver"] = "mumps"
            out = nlp.solve(prob, x, lb, ub, zeros, zeros, opts, stage=stage, progress=progress, mult_g0=mult0)
            if out.status != INVALID_OPTION:  # it was the solver: MUMPS from now on
                DEFAULT_IPOPT["linear_solver"] = "mumps"
        total["iterations"] += out.iterations
        total["seconds"] += out.seconds
        total["kernel_seconds"] += out.kernel_seconds
        total["hessian_seconds"] += out.hessian_seconds
        total["evaluations"] += out.evaluations
        total["solves"] += 1
        x = out.x
        ipopt_info = dict(total, status=out.status, message=out.message)
        if out.ok:
            break
        # Frames turned far from their sources near the transport's singularity can
        # stall a solve: carry on from the last iterate with fresh sources.
        finite = bool(np.all(np.isfinite(x)))
        stopping = stop_reason() is not None  # SIGINT or the wall clock: no retry
        if finite and not stopping and attempt < MAX_REANCHORS and s.max_source_angle(x) > REANCHOR_ANGLE:
            continue
        asm.x = x
        try:
            last = asm.stage_result(stage, x, out.mult_g, lb, ub, ipopt_info)
        except Exception:  # the last iterate may be unusable; the error still stands
            last = None
        nlp.raise_for_status(out, stage, last, options)
    asm.x = x
    s.reanchor(x)
    if out.mult_g is not None:
        asm.multipliers = {key: out.mult_g[lo:hi].copy() for key, (lo, hi) in asm.row_keys}
    return asm.stage_result(stage, x, out.mult_g, lb, ub, ipopt_info)


def _default_solver_refused(opts: dict[str, Any], options: dict[str, Any] | None) -> bool:
    """Whether the solve that IPOPT refused an option of ran the default linear solver,
    not MUMPS, and the caller did not choose one: an Ipopt built without its run-time
    linear-solver loader (or on a system where the extension does not carry Pardiso's
    name) refuses "pardiso", and MUMPS, built into every Ipopt, is tried instead."""
    solver = opts.get("linear_solver")
    return solver != "mumps" and solver == DEFAULT_IPOPT.get("linear_solver") and "linear_solver" not in (options or {})


def twist_continuation(asm: Assembly, lb, ub, options, progress) -> StageResult:
    """Stage II in steps of at most TWIST_STEP at every end: a large twist applied at
    once starts Newton far from any equilibrium (a 90° turn of both ends would bend
    the whole arch about its strong axis)."""
    turn = [abs(c.angle - asm.clamp_start.get(key, c.angle)) for key, c in asm.clamps.items()]
    steps = max(1, math.ceil(max(turn, default=0.0) / TWIST_STEP - 1e-9))
    infos = []
    for step in range(1, steps + 1):
        asm.apply_clamps(step / steps)
        result = ipopt_solve(asm, "II", lb, ub, options, progress)
        infos.append(result.ipopt)
    result.ipopt = dict(infos[-1], continuation_steps=steps)
    for key in (
        "iterations",
        "seconds",
        "kernel_seconds",
        "hessian_seconds",
        "evaluations",
        "solves",
    ):
        result.ipopt[key] = sum(i[key] for i in infos)
    return result


# Stage III's equilibrium is chosen by a pilot model of PILOT_EDGES edges per panel
# (more on a panel with many crossings: PILOT_EDGES_PER_BAY between two of them) when a
# panel's edges are outside [1, PILOT_WINDOW] × its pilot count; the pilot's shape is
# then carried to the design's edges and solved there. A design can have several
# equilibria close in energy, and the direct path from the Stage II shape picks among
# them by the mesh: the gridshell's direct Stage III was 14669 J at 25 edges, 14443 ±
# 15 J from 38 to 125, 13789 J at 150 (and took 36 s there); with the pilot every count
# from 25 to 150 lands within 0.2 % of 14443 J, the transfer solve taking 5-8 IPOPT
# iterations (docs/rod-accuracy.md). Within the window the direct solve is kept: it was
# on the pilot's branch for the gridshell from 38 to 125 edges and the trefoil and the
# pentafoil at every count, not for a basket at 60 edges (apex −2 %); the pilot at every
# count cost the trefoil's rod stages 2.3×.
PILOT_EDGES = 50
PILOT_EDGES_PER_BAY = 6
PILOT_WINDOW = 2.0


def pilot_edges(design: Design) -> list[int]:
    """Each panel's edge count in the pilot model of Stage III: PILOT_EDGES, or
    PILOT_EDGES_PER_BAY per stretch between crossings when that is more."""
    crossings = [0] * len(design.panels)
    for o in design.overlaps:
        for name in (o.over, o.under):
            crossings[design.panel_index(name)] += 1
    return [max(PILOT_EDGES, PILOT_EDGES_PER_BAY * (c + 1)) for c in crossings]


def needs_pilot(design: Design) -> bool:
    """Whether Stage III goes through the pilot model: the design has overlaps (without
    them Stage III is Stage II's equilibrium) and some panel's edges are outside
    [1, PILOT_WINDOW] × its pilot count."""
    return bool(design.overlaps) and any(
        not (m <= p.edges <= PILOT_WINDOW * m) for p, m in zip(design.panels, pilot_edges(design), strict=True)
    )


def resample(values: np.ndarray, n: int, midpoints: bool) -> np.ndarray:
    """Rows of ``values`` (one per vertex of a polyline of equal edges, or one per edge
    midpoint) at n + 1 vertices (or n midpoints) spaced equally along the same panel,
    on the cubic through the four nearest rows (``point_weights``)."""
    m = len(values) - 1  # intervals between the rows
    if midpoints:
        # edge midpoints of an m + 1 edge panel at (i + ½) / (m + 1), in row units
        u = ((np.arange(n) + 0.5) * (m + 1) / n - 0.5).clip(0.0, m)
    else:
        u = np.arange(n + 1) * m / n
    # point_weights for every point at once (a panel has ≥ 6 edges, so ≥ 4 rows): the
    # cubic through rows first … first + 3
    first = np.clip(np.minimum(u.astype(int), m - 1) - 1, 0, m - 3)
    t = u - first
    out = np.zeros((len(u), values.shape[1]))
    for a in range(4):
        w = np.ones_like(t)
        for b in range(4):
            if b != a:
                w *= (t - b) / (a - b)
        out += w[:, None] * values[first + a]
    return out


def carry_shape(source: Assembly, x_source: np.ndarray, target: Assembly, x: np.ndarray) -> np.ndarray:
    """``x`` with the centrelines and material frames of ``source``'s state
    ``x_source`` (the same panels at other edge counts): positions on the cubic through
    the source's vertices (the ends kept), each edge's m₁ from the source's m₁ along the
    panel, as an angle in the target's frames with the twist between edges kept under
    half a turn (so whole turns carry over from the target's own start)."""
    x = x.copy()
    s = target.system
    for k in range(len(target.design.panels)):
        src = source.vertices(x_source, k)
        verts = resample(src, s.n_edges(k), midpoints=False)
        verts[0], verts[-1] = src[0], src[-1]
        o = s.rod_offset(k)
        x[o : o + verts.size] = verts.ravel()
    s.reanchor(x)
    for k in range(len(target.design.panels)):
        n = s.n_edges(k)
        m1 = resample(np.asarray(source.system.frames(x_source, k)["m1"]), n, midpoints=True)
        f = s.frames(x, k)
        t, d1, d2 = (np.asarray(f[key]) for key in ("tangents", "d1", "d2"))
        m1 -= np.einsum("ij,ij->i", m1, t)[:, None] * t
        phi = np.arctan2(np.einsum("ij,ij->i", m1, d2), np.einsum("ij,ij->i", m1, d1))
        ref_twist = np.asarray(f["reference_twist"])
        theta = target.thetas(x, k).copy()
        theta[0] += wrap(phi[0] - theta[0])
        for e in range(1, n):
            # material twist θₑ − θₑ₋₁ + reference twist within half a turn
            ahead = theta[e - 1] - ref_twist[e - 1]
            theta[e] = ahead + wrap(phi[e] - ahead)
        i0 = s.theta_index(k, 0)
        x[i0 : i0 + n] = theta
    return x


def stage_three(asm: Assembly, lb, ub, options, progress) -> StageResult:
    """Stage III from the Stage II shape in ``asm`` (set up by ``setup_stage_three``),
    through the pilot model when ``needs_pilot``: its Stages I-III are solved, its
    shape carried to these edges (``carry_shape``) and solved here. If the pilot or the
    solve from its shape fails, Stage III is solved directly, as without a pilot."""
    if not needs_pilot(asm.design):
        return ipopt_solve(asm, "III", lb, ub, options, progress)
    design = asm.design
    edges = pilot_edges(design)
    start = asm.x.copy()
    pilot_info: dict[str, Any] = {"edges": edges}

    def quiet(event: dict[str, Any]) -> Any:  # the pilot's iterations are not shown; stops still stop it
        return False if stop_reason() is not None else None

    result = None
    began = time.perf_counter()
    try:
        model = replace(design, panels=tuple(replace(p, edges=m) for p, m in zip(design.panels, edges, strict=True)))
        pilot, results = run_stages(model, ("I", "II", "III"), options, quiet)
    except (SolveError, DesignError) as e:
        reason = stop_reason()
        if reason is not None:  # the pilot's iterate is another model's: none is kept
            raise Interrupted("III", reason) from e
        pilot_info["failed"] = str(e)
    else:
        pilot_info.update(
            energy=results["III"].energy["total"],
            iterations=sum(r.ipopt["iterations"] for r in results.values()),
            seconds=time.perf_counter() - began,  # wall time of its Stages I-III
        )
        asm.x = carry_shape(pilot, pilot.x, asm, np.clip(start, lb, ub))
        try:
            result = ipopt_solve(asm, "III", lb, ub, options, progress)
        except SolveError as e:
            if stop_reason() is not None:
                raise
            pilot_info["failed"] = f"the solve from its shape: {e}"
    if result is None:
        asm.x = start
        result = ipopt_solve(asm, "III", lb, ub, options, progress)
    result.ipopt["pilot"] = pilot_info
    return result


def run_stages(
    design: Design, stages=("I", "II", "III"), ipopt_options=None, progress: Progress | None = None
) -> tuple[Assembly, dict[str, StageResult]]:
    """Runs the requested stages in order; each starts from the previous result."""
    asm = Assembly(design)
    results: dict[str, StageResult] = {}
    order = ("I", "II", "III")
    wanted = [s for s in order if s in stages]
    if wanted and wanted != list(order[: order.index(wanted[-1]) + 1]):
        raise DesignError(
            "stages", f"{list(stages)}: stages run in order from I (I; I,II; I,II,III)", list(stages)
        )
    for name in wanted:
        if name == "I":
            lb, ub = asm.setup_stage_one()
        elif name == "II":
            lb, ub = asm.setup_clamped(twist=True)
        else:
            lb, ub = asm.setup_stage_three()
        if progress:
            progress({"stage": name, "event": "start"})
        try:
            if name == "II":
                results[name] = twist_continuation(asm, lb, ub, ipopt_options, progress)
            elif name == "III":
                results[name] = stage_three(asm, lb, ub, ipopt_options, progress)
            else:
                results[name] = ipopt_solve(asm, name, lb, ub, ipopt_options, progress)
        except SolveError as e:
            e.partial = results
            raise
        if progress:
            progress({"stage": name, "event": "done", "ipopt": results[name].ipopt})
    return asm, results
