"""The shell stage: discrete shells relaxed pseudo-dynamically until intersection-free.

The physics lives in Rust (``crates/shell``, exposed as ``interlace._core.ShellMesh`` and
``interlace._core.ShellSimulation``); this module is the numpy-in/numpy-out driver:

* :func:`strip_mesh` / :func:`build_mesh` mesh panel mid-surfaces from rod centrelines, the
  per-edge width direction m1 and the width (rest state = the flat panel);
* :func:`relax` runs the Newmark relaxation with intersection-contour pushes on meshes built
  here or brought by the caller, with supports, coupling springs, optional gravity and a
  progress callback every N steps, and returns a :class:`ShellResult`.

>>> import numpy as np
>>> x = np.c_[np.linspace(0, 1, 11), np.zeros(11), np.zeros(11)]
>>> m1 = np.tile([0.0, 1.0, 0.0], (10, 1))
>>> mesh = build_mesh([StripPanel(x, m1, 0.1)])
>>> result = relax(mesh, ShellMaterial(thickness=0.01), max_steps=10)
>>> result.intersections
0
"""

from __future__ import annotations

import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any

import numpy as np

from . import _core
from .errors import DesignError, InterlaceError
from .interrupt import stop_reason
from .stages import coupling_normal, overlap_point, point_position

if TYPE_CHECKING:
    from .design import Design
    from .result import StageResult

__all__ = [
    "Coupling",
    "MeshPanel",
    "ShellMaterial",
    "ShellNotConvergedError",
    "ShellResult",
    "StripPanel",
    "build_mesh",
    "relax",
    "strip_mesh",
]


@dataclass(frozen=True)
class ShellMaterial:
    """Plate material of a panel (SI): E (Pa), nu, thickness t (m), density rho (kg/m³)."""

    young: float = 8.0e9
    poisson: float = 0.3
    thickness: float = 0.015
    density: float = 500.0

    def as_tuple(self) -> tuple[float, float, float, float]:
        return (float(self.young), float(self.poisson), float(self.thickness), float(self.density))


@dataclass(frozen=True)
class StripPanel:
    """A panel meshed from a rod: centreline (n+1, 3), m1 (n, 3), width (m).

    ``edge_length`` is the target mesh edge (default: the rod's rest edge length);
    ``rest_length`` the flat panel's length (default: the centreline's length);
    ``clamp_edges`` the rod edges clamped at each end (their mesh vertices are the supports);
    ``min_rows`` the minimum number of vertex rows across the width (odd, >= 3; bending
    accuracy: 3 rows ~13 % too soft in a cantilever, 5 rows ~3 %, 7 rows ~2 %);
    ``anchors`` the rod vertices that must be mesh vertices (e.g. coupled ones)."""

    centreline: Any
    m1: Any
    width: float
    edge_length: float | None = None
    rest_length: float | None = None
    clamp_edges: int = 1
    min_rows: int = 5
    anchors: tuple[int, ...] = ()


@dataclass(frozen=True)
class MeshPanel:
    """A caller mesh as one panel: vertices (k, 3), triangles (m, 3) with panel-local ids,
    rest vertices (k, 3) defaulting to the vertices (then the input shape is stress-free)."""

    vertices: Any
    triangles: Any
    rest: Any = None


@dataclass(frozen=True)
class Coupling:
    """A stiff spring between the points a and b holding p_a − p_b = ``vector`` or
    |p_a − p_b| = ``distance`` (exactly one), stiffness in N/m (default: the simulation's).
    A point is a global vertex id or one or two (vertex, weight) pairs, weights summing
    to 1 (a place along a mesh edge). With ``frame`` = (P, Q, R, S), vertex ids of the
    over panel (x_Q − x_P along it, x_S − x_R across it), the vector is held in that
    frame (its components there at the positions it is added at) and turns with the panel
    (crates/shell/src/framed_coupling.rs)."""

    a: int | tuple[tuple[int, float], ...]
    b: int | tuple[tuple[int, float], ...]
    vector: tuple[float, float, float] | None = None
    distance: float | None = None
    stiffness: float | None = None
    frame: tuple[int, int, int, int] | None = None


@dataclass
class ShellResult:
    """Geometry and diagnostics of a relaxation (also attached, partial, to
    :class:`ShellNotConvergedError`)."""

    vertices: np.ndarray
    triangles: np.ndarray
    triangle_panels: np.ndarray
    vertex_panels: np.ndarray
    centrelines: list[np.ndarray]
    centreline_ids: list[np.ndarray]
    intersections: int
    intersection_sites: list[dict[str, Any]]
    steps: int
    seconds: float
    converged: bool
    residual: float
    energy: dict[str, float]
    reactions: np.ndarray
    coupling_violations: np.ndarray
    last_report: dict[str, Any] = field(default_factory=dict)

    def panel_vertices(self, panel: int) -> np.ndarray:
        """Vertices of one panel (k, 3)."""
        v: np.ndarray = self.vertices[self.vertex_panels == panel]
        return v

    def panel_triangles(self, panel: int) -> np.ndarray:
        """Triangles of one panel with panel-local vertex ids (m, 3)."""
        first = int(np.flatnonzero(self.vertex_panels == panel)[0])
        t: np.ndarray = self.triangles[self.triangle_panels == panel] - first
        return t


class ShellNotConvergedError(InterlaceError, RuntimeError):
    """The relaxation reached its step limit (or was stopped) with crossing triangle pairs
    left or not at rest. ``result`` holds the partial geometry, ``remaining`` the number of
    crossing pairs and ``sites`` where they are."""

    def __init__(self, message: str, result: ShellResult, hint: str | None = None):
        self.result = result
        self.remaining = result.intersections
        self.sites = result.intersection_sites
        self.hint = hint  # what to change, when the stage knows better than the pipeline
        super().__init__(message)


def _points(a: Any, what: str, rows: int | None = None) -> np.ndarray:
    arr = np.ascontiguousarray(np.asarray(a, dtype=np.float64))
    if arr.ndim != 2 or arr.shape[1] != 3:
        raise ValueError(f"{what}: expected shape (k, 3), got {arr.shape}")
    if rows is not None and arr.shape[0] != rows:
        raise ValueError(f"{what}: expected {rows} rows, got {arr.shape[0]}")
    if not np.all(np.isfinite(arr)):
        raise ValueError(f"{what}: non-finite values")
    return arr


def _triangles(a: Any) -> np.ndarray:
    arr = np.asarray(a)
    if arr.ndim != 2 or arr.shape[1] != 3:
        raise ValueError(f"triangles: expected shape (m, 3), got {arr.shape}")
    if arr.size and not np.issubdtype(arr.dtype, np.integer):
        if not np.all(np.equal(np.mod(arr, 1), 0)):
            raise ValueError("triangles: vertex ids must be integers")
    return np.ascontiguousarray(arr, dtype=np.int64)


def build_mesh(panels: Sequence[StripPanel | MeshPanel]) -> _core.ShellMesh:
    """All panels in one mesh (panel ids in the given order)."""
    mesh = _core.ShellMesh()
    for p in panels:
        if isinstance(p, StripPanel):
            x = _points(p.centreline, "centreline")
            m1 = _points(p.m1, "m1", rows=len(x) - 1)
            mesh.add_strip(
                x,
                m1,
                float(p.width),
                edge_length=p.edge_length,
                rest_length=p.rest_length,
                clamp_edges=int(p.clamp_edges),
                min_rows=int(p.min_rows),
                anchors=[int(a) for a in p.anchors],
            )
        elif isinstance(p, MeshPanel):
            v = _points(p.vertices, "vertices")
            rest = None if p.rest is None else _points(p.rest, "rest", rows=len(v))
            mesh.add_mesh(v, _triangles(p.triangles), rest)
        else:
            raise TypeError(f"panels must be StripPanel or MeshPanel, got {type(p).__name__}")
    return mesh


def strip_mesh(centreline: Any, m1: Any, width: float, **options: Any) -> dict[str, Any]:
    """Mesh one strip; returns vertices, rest vertices, triangles, the centreline (middle row)
    and support vertex ids and the layout (rows, segments, edge_length, ...)."""
    mesh = build_mesh([StripPanel(centreline, m1, width, **options)])
    info = mesh.panel(0)
    return {
        "vertices": mesh.vertices,
        "rest_vertices": mesh.rest_vertices,
        "triangles": mesh.triangles,
        "centreline": info["centreline"],
        "supports": info["supports"],
        "layout": info["strip"],
    }


def _materials(material: Any, n_panels: int) -> list[tuple[float, float, float, float]]:
    items = material if isinstance(material, (list, tuple)) and not _is_tuple4(material) else [material]
    out = []
    for m in items:
        if isinstance(m, ShellMaterial):
            out.append(m.as_tuple())
        elif _is_tuple4(m):
            a, b, c, d = (float(v) for v in m)
            out.append((a, b, c, d))
        else:
            raise TypeError(f"material must be a ShellMaterial or (E, nu, t, rho), got {m!r}")
    if len(out) not in (1, n_panels):
        raise ValueError(f"{len(out)} materials for {n_panels} panels (give one per panel or one for all)")
    return out


def _is_tuple4(m: Any) -> bool:
    return isinstance(m, (list, tuple)) and len(m) == 4 and all(isinstance(v, (int, float)) for v in m)


def _result(
    sim: _core.ShellSimulation, mesh: _core.ShellMesh, seconds: float, converged: bool
) -> ShellResult:
    sites = sim.intersections()
    ids = [mesh.panel(k)["centreline"] for k in range(mesh.n_panels)]
    x = sim.positions
    return ShellResult(
        vertices=x,
        triangles=sim.triangles,
        triangle_panels=sim.triangle_panels,
        vertex_panels=mesh.vertex_panels,
        centrelines=[x[i] for i in ids],
        centreline_ids=ids,
        intersections=len(sites),
        intersection_sites=sites,
        steps=sim.steps,
        seconds=seconds,
        converged=converged,
        residual=sim.residual(),
        energy=sim.energy(),
        reactions=sim.reactions(),
        coupling_violations=sim.coupling_violations(),
        last_report=sim.last_report,
    )


def simulation(
    mesh: _core.ShellMesh | Sequence[StripPanel | MeshPanel],
    material: Any = ShellMaterial(),
    *,
    fix_supports: bool = True,
    fixed: Sequence[int] | None = None,
    couplings: Sequence[Coupling] = (),
    gravity: Sequence[float] | None = None,
    positions: np.ndarray | None = None,
    **options: Any,
) -> _core.ShellSimulation:
    """A ready :class:`interlace._core.ShellSimulation` (for stepping by hand), starting
    from ``positions`` (default: the mesh's own; the couplings are added there);
    ``options`` are the keyword options of ``ShellSimulation`` (dt, stability, h0,
    residual_tolerance, ...)."""
    if not isinstance(mesh, _core.ShellMesh):
        mesh = build_mesh(mesh)
    if gravity is not None:
        options["gravity"] = tuple(float(g) for g in gravity)
    sim = _core.ShellSimulation(mesh, _materials(material, mesh.n_panels), **options)
    if positions is not None:
        sim.set_positions(np.ascontiguousarray(positions, dtype=float))
    if fix_supports:
        sim.fix_supports()
    if fixed is not None:
        sim.fix_vertices([int(i) for i in np.asarray(fixed, dtype=np.int64).ravel()])
    for c in couplings:
        vec = None if c.vector is None else tuple(float(v) for v in c.vector)
        sim.add_coupling(
            _point_arg(c.a), _point_arg(c.b), vector=vec, distance=c.distance, stiffness=c.stiffness, frame=c.frame
        )
    return sim


def _point_arg(p: int | Sequence[tuple[int, float]]) -> int | list[tuple[int, float]]:
    if isinstance(p, int | np.integer):
        return int(p)
    return [(int(i), float(w)) for i, w in p]


def relax(
    mesh: _core.ShellMesh | Sequence[StripPanel | MeshPanel],
    material: Any = ShellMaterial(),
    *,
    fix_supports: bool = True,
    fixed: Sequence[int] | None = None,
    couplings: Sequence[Coupling] = (),
    gravity: Sequence[float] | None = None,
    max_steps: int = 20000,
    progress: Callable[[dict[str, Any]], Any] | None = None,
    progress_every: int = 100,
    raise_on_failure: bool = True,
    **options: Any,
) -> ShellResult:
    """Relax panel meshes until intersection-free (exact check over all triangle pairs) and,
    unless ``require_rest=False``, at rest.

    ``mesh``: a :class:`interlace._core.ShellMesh` or a sequence of :class:`StripPanel` /
    :class:`MeshPanel`. ``material``: one :class:`ShellMaterial` (or (E, nu, t, rho)) for all
    panels or one per panel. ``fix_supports`` fixes the strips' support vertices; ``fixed``
    adds global vertex ids; ``couplings`` are :class:`Coupling` springs; ``gravity`` e.g.
    (0, 0, -9.81). ``progress(report)`` is called every ``progress_every`` steps with the step
    report (step, crossing_pairs, residual, energy, ...); returning False stops the run.
    Other keywords go to ``ShellSimulation`` (dt, stability, corrector_iterations,
    viscous_damping, kinetic_damping, contact, self_contact, repulsion, h0, g0, coupling_stiffness,
    residual_tolerance, displacement_tolerance, require_rest, mass_update_interval, membrane,
    bending, length_coefficient, area_coefficient, bending_coefficient, gauss_curvature).

    Raises :class:`ShellNotConvergedError` (with the partial result) when the step limit is
    reached first, unless ``raise_on_failure=False`` (then ``result.converged`` is False)."""
    if not isinstance(mesh, _core.ShellMesh):
        mesh = build_mesh(mesh)
    if max_steps < 0:
        raise ValueError(f"max_steps must be >= 0, got {max_steps}")
    sim = simulation(
        mesh,
        material,
        fix_supports=fix_supports,
        fixed=fixed,
        couplings=couplings,
        gravity=gravity,
        **options,
    )
    start = time.perf_counter()
    try:
        sim.run(int(max_steps), int(progress_every) if progress else 0, progress)
    except _core.ShellNotConverged as e:
        result = _result(sim, mesh, time.perf_counter() - start, converged=False)
        if raise_on_failure:
            raise ShellNotConvergedError(str(e), result) from None
        return result
    return _result(sim, mesh, time.perf_counter() - start, converged=True)


# -- the pipeline's shell stage -------------------------------------------------------


def rod_panels(design: Design, stage: StageResult) -> list[StripPanel]:
    """Mid-surface strips of a rod stage's panels on the ruled surfaces of the ribbons the
    rods' edges and material frames discretise (docs/shell-calibration.md; rest state: the
    flat panels, unstrained by a developable rod shape), with at least the design's ``shell.rows`` vertex rows across the
    width. No anchors but the ends: the couplings sit at weighted places along the mesh's
    centreline (:func:`coupled_point`), wherever its vertices fall."""
    rows = design.shell.rows or StripPanel.min_rows
    return [
        StripPanel(state.vertices, state.m1, p.width, min_rows=rows)
        for p, state in zip(design.panels, stage.panels, strict=True)
    ]


def rod_plate_energy(design: Design, stage: StageResult) -> float:
    """The energy (J) a plate has on a rod stage's shape meshed by :func:`rod_panels`: the
    shell's counterpart of the rod energy, against which the mesh is calibrated
    (docs/shell-calibration.md). The ruled mesh has straight rulings across the width, so

    * bending (both axes) is the plate's cylindrical bending, D = Et³/12(1−ν²) per width
      instead of the beam's Et³/12: the rod's bending energy times 1/(1−ν²) (the strong
      axis goes into the membrane under the same plane-strain factor);
    * twist is the plate's D(1−ν)τ²·w = GJτ²/2 with J = w t³/3: the rod's twist energy;
    * the helicoid of twist τ stretches the row at u by u²τ²/2, which the rod does not
      store: E t τ⁴ w⁵ / (640(1−ν²)) per length (rulings straight, centreline unstretched).

    The relaxed shell may store less where the panels are free to curl across the width
    (anticlastic curvature; Searle's parameter w²/(R t) of the case studies is 0.3–10)."""
    total = 0.0
    for p, st in zip(design.panels, stage.panels, strict=True):
        m = p.material
        plate = 1.0 / (1.0 - m.nu**2)
        ds = p.length / p.edges  # Voronoi length of an interior vertex
        tau = np.asarray(st.twist_rate, dtype=float)
        helicoid = m.E * p.thickness * p.width**5 * plate / 640.0 * float(np.sum(tau**4)) * ds
        total += plate * st.energy["bend"] + st.energy["twist"] + helicoid
    return total


def coupled_point(mesh: _core.ShellMesh, panel: int, point: tuple[int, float]) -> tuple[tuple[int, float], ...]:
    """The mesh point at the rod point (edge e, s) of a strip panel, as (vertex, weight)
    pairs of two centreline vertices: at the rest arc length interpolated linearly between
    the rod's vertices and edge midpoints (the layout's ``rod_s``; the mesh's curve runs
    from edge midpoint to edge midpoint around each rod vertex)."""
    info = mesh.panel(panel)
    ids = np.asarray(info["centreline"], dtype=np.int64)
    at = np.asarray(info["strip"]["rod_s"], dtype=float)
    e, s = point
    arc = float(np.interp(2.0 * (e + s), np.arange(len(at), dtype=float), at))
    rest = np.asarray(mesh.rest_vertices, dtype=float)[ids, 0]
    j = int(np.clip(np.searchsorted(rest, arc) - 1, 0, len(ids) - 2))
    t = float(np.clip((arc - rest[j]) / (rest[j + 1] - rest[j]), 0.0, 1.0))
    return ((int(ids[j]), 1.0 - t), (int(ids[j + 1]), t))


def point_at(x: np.ndarray, point: Sequence[tuple[int, float]]) -> np.ndarray:
    """Position of a weighted mesh point."""
    return sum((w * x[i] for i, w in point), np.zeros(3))


def coupling_frame(mesh: _core.ShellMesh, panel: int, point: Sequence[tuple[int, float]]) -> tuple[int, int, int, int]:
    """The frame (P, Q, R, S) of a strip panel at its centreline point ``point``: P, Q the
    two centreline vertices around it, R, S the vertices of its two boundary rows nearest
    to it in the flat rest state (the section's chord, as the rod's m₁)."""
    info = mesh.panel(panel)
    rest = np.asarray(mesh.rest_vertices, dtype=float)
    own = np.arange(info["vertex_offset"], info["vertex_offset"] + info["vertex_count"])
    (p, _), (q, _) = point[0], point[-1]
    at = sum(w * rest[i] for i, w in point)
    half = 0.5 * float(info["strip"]["width"])
    across = [int(own[np.argmin(np.linalg.norm(rest[own] - (at + [0.0, side, 0.0]), axis=1))]) for side in (-half, half)]
    return int(p), int(q), across[0], across[1]


# Whether a stacked overlap's offset turns with the over panel (its frame at the coupled
# point) as in the rod stages, rather than staying a fixed world vector (a ball joint):
# docs/shell-solver.md, "Couplings that turn with the panel".
FRAMED_COUPLINGS = True


def rod_couplings(design: Design, stage: StageResult, mesh: _core.ShellMesh) -> list[Coupling]:
    """Stage III's overlaps as stiff springs between the mesh points at the rod's coupled
    points (:func:`coupled_point`), holding the rod's offset there: for stacked the
    vector p_over − p_under of Stage III, in the over panel's frame at its point
    (:func:`coupling_frame`, turning with the panel as the rod's v = δ m₂ does; a fixed
    world vector without :data:`FRAMED_COUPLINGS`), for vertical the same vector fixed in
    the world, for proximity its length.

    The mesh's centreline is the ribbon that rounds the rod's vertices (≈ hφ/8 inside a
    vertex turning by φ), so the mesh points are not quite the rod's: on the 3 × 3 basket
    at 30 edges their offset is 0.69–1.26 of the design's 30 mm. The couplings hold the
    design's offset, not the meshed one; :func:`snap_to_rod_points` moves the points there
    before the relaxation (docs/shell-solver.md, "Couplings hold the design's offset")."""
    out = []
    for ov in stage.overlaps:
        ko, ku = design.panel_index(ov["over"]), design.panel_index(ov["under"])
        po = overlap_point(ov, "over", design.panels[ko].edges)
        pu = overlap_point(ov, "under", design.panels[ku].edges)
        a, b = coupled_point(mesh, ko, po), coupled_point(mesh, ku, pu)
        v = point_position(stage.panels[ko].vertices, po) - point_position(stage.panels[ku].vertices, pu)
        vector = (float(v[0]), float(v[1]), float(v[2]))
        if ov["kind"] == "proximity":
            out.append(Coupling(a, b, distance=float(np.linalg.norm(v))))
        elif ov["kind"] == "stacked" and FRAMED_COUPLINGS:
            out.append(Coupling(a, b, vector=vector, frame=coupling_frame(mesh, ko, a)))
        else:
            out.append(Coupling(a, b, vector=vector))
    return out


def _wendland(r: np.ndarray) -> np.ndarray:
    """Wendland's C² bump (1 − r)⁴(4r + 1) on r < 1: positive definite as an
    interpolation kernel, so the snap's small system always has a solution."""
    r = np.minimum(np.abs(r), 1.0)
    out: np.ndarray = (1.0 - r) ** 4 * (4.0 * r + 1.0)
    return out


def _smoothstep(t: np.ndarray) -> np.ndarray:
    t = np.clip(t, 0.0, 1.0)
    out: np.ndarray = t * t * (3.0 - 2.0 * t)
    return out


# Half-width of the snap's bump around a coupled point, in rod edges: the mesh's
# difference from the rod varies over an edge (it rounds each vertex).
SNAP_WIDTH = 2.0


def snap_to_rod_points(design: Design, stage: StageResult, mesh: _core.ShellMesh) -> np.ndarray:
    """The mesh's positions with every coupled mesh point (:func:`coupled_point`) moved
    onto the rod's coupled point of Stage III: each panel's cross-sections translated by a
    smooth field along its rest arc length (Wendland bumps of half-width
    :data:`SNAP_WIDTH` rod edges at its coupled points, solved to hit each one exactly,
    tapered to zero over as much at the clamped ends, which do not move).

    The mesh's centreline rounds the rod's vertices (≈ hφ/8 inside a vertex turning by
    φ), the rod's coupled point lies on the cubic through them: at 12 edges on the basket
    weave that put two coupled points 19 mm the wrong way round against a 30 mm offset.
    Snapped, the couplings start satisfied at the rod's offsets, in the rod's order."""
    x = np.asarray(mesh.vertices, dtype=float).copy()
    rest = np.asarray(mesh.rest_vertices, dtype=float)
    points: dict[int, list[tuple[tuple[tuple[int, float], ...], np.ndarray]]] = {}
    for ov in stage.overlaps:
        for role in ("over", "under"):
            k = design.panel_index(ov[role])
            at = overlap_point(ov, role, design.panels[k].edges)
            point = coupled_point(mesh, k, at)
            move = point_position(stage.panels[k].vertices, at) - point_at(x, point)
            points.setdefault(k, []).append((point, move))
    for k, items in points.items():
        info = mesh.panel(k)
        own = np.arange(info["vertex_offset"], info["vertex_offset"] + info["vertex_count"])
        width = SNAP_WIDTH * design.panels[k].edge_length
        s_own = rest[own, 0]
        half = 0.5 * float(info["strip"]["rest_length"])
        clamped = rest[np.asarray(info["supports"], dtype=np.int64), 0]
        lo = float(clamped[clamped < half].max(initial=-np.inf))
        hi = float(clamped[clamped > half].min(initial=np.inf))

        def taper(s: np.ndarray, lo: float = lo, hi: float = hi, w: float = width) -> np.ndarray:
            out: np.ndarray = _smoothstep((s - lo) / w) * _smoothstep((hi - s) / w)
            return out

        # a coupling next to a clamp keeps its meshed place
        items = [(p, m) for p, m in items if taper(point_at(rest, p)[:1])[0] > 0.1]
        if not items:
            continue
        centres = np.array([point_at(rest, p)[0] for p, _ in items])

        def field(s: np.ndarray, c: np.ndarray = centres, taper: Any = taper, w: float = width) -> np.ndarray:
            """The bumps' values (len(s), len(c)) at rest arc lengths s, tapered."""
            out: np.ndarray = taper(s)[:, None] * _wendland((s[:, None] - c[None, :]) / w)
            return out

        # each row the field at the point as the mesh has it (the weighted mean of its
        # two vertices), so that the snapped point lands on the rod's exactly
        basis = np.array([sum(w * field(rest[[i], 0])[0] for i, w in p) for p, _ in items])
        weights = np.linalg.lstsq(basis, np.array([m for _, m in items]), rcond=None)[0]
        x[own] += field(s_own) @ weights
    return x


def _near_pairs(
    vertices: np.ndarray,
    triangles: np.ndarray,
    tri_panels: np.ndarray,
    reach: float,
    only: tuple[np.ndarray, np.ndarray] | None = None,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Every (vertex, triangle of another panel) pair closer than ``reach`` (k, 2), sorted,
    their exact distances (k,) and each vertex's panel (−1: in no triangle);
    ``only`` = (vertex mask, triangle mask) keeps the pairs of a selected vertex and a
    selected triangle (``_core.near_pairs``: a grid in Rust, 0.1 s of numpy a call
    before on the trefoil)."""
    x = np.asarray(vertices, dtype=float)
    tris = np.asarray(triangles, dtype=np.int64)
    tp = np.asarray(tri_panels, dtype=np.int64)
    vert_panel = np.full(len(x), -1, dtype=np.int64)
    vert_panel[tris.ravel()] = np.repeat(tp, 3)
    masks = (None, None) if only is None else (np.asarray(only[0], bool), np.asarray(only[1], bool))
    pairs, d = _core.near_pairs(x, tris, tp, float(reach), *masks)
    return pairs, d, vert_panel


def _gap_query(
    vertices: np.ndarray, triangles: np.ndarray, tri_panels: np.ndarray, thickness: Sequence[float] | np.ndarray
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, float]:
    """The arrays of the face-gap queries and their reach: the longest edge or the
    largest thickness, whichever is longer, so that every pair closer than its
    half-thicknesses is found, also where a panel is thicker than the mesh's edges (a 50
    mm square section: within the edge alone, faces 34 mm through each other were not
    seen, and min_clearance was inf)."""
    x = np.asarray(vertices, dtype=float)
    tris = np.asarray(triangles, dtype=np.int64)
    t = np.asarray(thickness, dtype=float)
    edge = float(np.linalg.norm(x[tris[:, 0]] - x[tris[:, 1]], axis=1).max(initial=0.0))
    return x, tris, np.asarray(tri_panels, dtype=np.int64), t, max(edge, float(t.max(initial=0.0)))


def _face_gaps(
    vertices: np.ndarray,
    triangles: np.ndarray,
    tri_panels: np.ndarray,
    thickness: Sequence[float] | np.ndarray,
    only: tuple[np.ndarray, np.ndarray] | None = None,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The (vertex, triangle of another panel) pairs within the longest edge or the
    largest thickness, whichever is longer, their face gaps (m: mid-surface distance
    minus the half-thicknesses, negative where the faces overlap) and each vertex's
    panel; ``only`` as in :func:`_near_pairs`."""
    x, tris, tp, t, reach = _gap_query(vertices, triangles, tri_panels, thickness)
    pairs, d, vert_panel = _near_pairs(x, tris, tp, reach, only)
    gap = d - 0.5 * (t[vert_panel[pairs[:, 0]]] + t[tp[pairs[:, 1]]])
    return pairs, gap, vert_panel


def _edge_face_gaps(
    vertices: np.ndarray,
    triangles: np.ndarray,
    tri_panels: np.ndarray,
    thickness: Sequence[float] | np.ndarray,
    fixed: np.ndarray | None = None,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The edge pairs of different panels within the reach of :func:`_face_gaps`: their
    vertices (k, 4), face gaps (m, as there) and the two panels (k, 2). The distance
    between two triangle meshes is the least of the vertex–triangle and the edge–edge
    distances; the second is the smaller where an edge crosses another panel's edge
    (boundary to boundary) or ridge, between the vertices. Pairs of two edges whose four
    vertices are all ``fixed`` (two clamped supports: the design's, checked before the
    shell stage by :func:`_check_supports_apart`) are left out."""
    x, tris, tp, t, reach = _gap_query(vertices, triangles, tri_panels, thickness)
    quads, d = _core.near_edge_pairs(x, tris, tp, reach)
    if fixed is not None:
        moving = ~np.asarray(fixed, dtype=bool)[quads].all(axis=1)
        quads, d = quads[moving], d[moving]
    vert_panel = np.full(len(x), -1, dtype=np.int64)
    vert_panel[tris.ravel()] = np.repeat(tp, 3)
    panels = vert_panel[quads[:, [0, 2]]]
    return quads, d - 0.5 * (t[panels[:, 0]] + t[panels[:, 1]]), panels


def min_clearance(
    vertices: np.ndarray,
    triangles: np.ndarray,
    tri_panels: np.ndarray,
    thickness: Sequence[float] | np.ndarray,
    fixed: np.ndarray | None = None,
) -> float:
    """Smallest gap (m) between the faces of two different panels: the mid-surface
    distance of every vertex to the nearby triangles of the other panels and of every
    edge to the nearby edges of the other panels, minus half of each thickness.
    Negative where panels overlap within their thickness. ``fixed``: as in
    :func:`_edge_face_gaps`."""
    gap = _face_gaps(vertices, triangles, tri_panels, thickness)[1]
    edge_gap = _edge_face_gaps(vertices, triangles, tri_panels, thickness, fixed)[1]
    return float(min(gap.min(initial=np.inf), edge_gap.min(initial=np.inf)))


# -- static equilibrium after separation -----------------------------------------------

# IPOPT tol on the forces in units of the largest support reaction F (raised to the
# round-off floor, see _force_floor).
STATIC_TOL = 1e-7
# Residual counted as static equilibrium: 1e-6 F, a millionth of the loads carried, or
# 10x the round-off floor where that is larger (light panels, stiff couplings).
AT_REST = 1e-6


def _force_floor(sim: _core.ShellSimulation) -> float:
    """Round-off floor of the net force (N): the stiffest springs (the couplings, 100x
    the elastic vertex stiffness) times the spacing of doubles at the positions. The
    solve cannot resolve forces below it (trefoil: reached 0.2x this)."""
    x = float(np.abs(sim.positions).max(initial=1.0))
    return float(sim.default_coupling_stiffness) * float(np.finfo(float).eps) * x


def at_rest_tolerance(sim: _core.ShellSimulation) -> float:
    """Residual (N) below which the shell counts as in static equilibrium."""
    return max(AT_REST * _force_scale(sim), 10.0 * _force_floor(sim))


def _force_scale(sim: _core.ShellSimulation) -> float:
    """Force scale (N) of the statics: the largest support reaction, else the largest
    free-vertex force, else 1."""
    r = float(np.linalg.norm(sim.reactions(), axis=1).max(initial=0.0))
    if r > 0.0 and np.isfinite(r):
        return r
    f = float(sim.residual())
    return f if f > 0.0 and np.isfinite(f) else 1.0


# Contact constraints of the static solve: (vertex, triangle of another panel) pairs
# closer than this many mean edge lengths at the start.
CONTACT_REACH = 2.0


def contact_pairs(
    sim: _core.ShellSimulation, thickness: Sequence[float], reach: float
) -> tuple[np.ndarray, np.ndarray]:
    """(vertex, triangle) pairs of different panels closer than ``reach`` (m) at the
    current positions (k, 2), not all four of whose vertices are fixed, and each pair's
    contact gap (t_a + t_b)/2 (m) from the panels' ``thickness``: the faces touch where
    the vertex–triangle distance is the gap."""
    tri_panel = np.asarray(sim.triangle_panels, dtype=np.int64)
    per_panel = np.asarray(thickness, dtype=float)
    if per_panel.shape != (int(tri_panel.max(initial=-1)) + 1,):
        raise ValueError(f"thickness: expected one per panel, got {per_panel.shape}")
    tris = np.asarray(sim.triangles, dtype=np.int64)
    pairs, _, vert_panel = _near_pairs(np.asarray(sim.positions), tris, tri_panel, reach)
    # A pair of fixed vertices only (two supports side by side) is a constant, which
    # IPOPT would find infeasible if the supports overlap within the thickness.
    fixed = np.asarray(sim.fixed, dtype=bool)
    pairs = pairs[~(fixed[pairs[:, 0]] & fixed[tris[pairs[:, 1]]].all(axis=1))]
    gaps = 0.5 * (per_panel[vert_panel[pairs[:, 0]]] + per_panel[tri_panel[pairs[:, 1]]])
    return pairs, gaps


# Whether the static solve's Hessian carries the repulsion's −k(δ − d)∇²d part and the
# contact constraints' curvature Σ λᵢ∇²dᵢ. Both are exact (Rust, tested) but indefinite
# at contacts, and IPOPT then regularises the whole Hessian: on the pentafoil, with both
# it added δ_w ~ 10⁶ per iteration and made 4 iterations in 100 s; with the constraint
# curvature only it took 64 iterations (22 s in IPOPT); with neither 31 (9.4 s), to the
# same minimum (23509.422 J). Trefoil: 23 / 24 / 23 iterations. Off by default, so the
# contact part of the Hessian is the Gauss–Newton k∇d∇dᵀ (docs/shell-solver.md).
REPULSION_CURVATURE = False
CONSTRAINT_CURVATURE = False

# Whether the contact solve also holds boundary edges of different panels a thickness
# apart (d(e_a, e_b) ≥ (t_a + t_b)/2, ShellSimulation.edge_contact_pairs): the pairs the
# vertex–face rows do not already hold, e.g. two strips crossing edge over edge, where no
# vertex need be near the crossing point (docs/shell-solver.md).
EDGE_CONTACT = True


def edge_contact_pairs(
    sim: _core.ShellSimulation, thickness: Sequence[float], reach: float, interior: bool = False
) -> tuple[np.ndarray, np.ndarray]:
    """(edge, edge) constraint pairs (k, 2) of the static solve at the current positions
    and their gaps (t_a + t_b)/2 (m): boundary edges of different panels within ``reach``
    (m), neither nearly parallel nor all four ends fixed (the vertex–face rows of
    :func:`contact_pairs` hold the rest)."""
    pairs, gaps = sim.edge_contact_pairs([float(t) for t in thickness], float(reach), interior)
    return np.asarray(pairs, dtype=np.int64).reshape(-1, 2), np.asarray(gaps, dtype=float)


class _StaticProblem:
    """IPOPT problem (nlp.solve's callback protocol): the shell's potential over all
    coordinates (fixed ones as lb == ub); a point where panels cross is rejected
    (nlp.EvaluationError), so IPOPT
    backtracks, and so is one whose straight path from the last accepted iterate has a
    conservative time of impact < 1 (continuous collision detection over every
    vertex–triangle and edge–edge pair of different panels, contact/ccd.rs): every
    accepted iterate is reached without anything passing through another panel.
    Potential and gradient are cached per x.

    The Hessian is the exact one from Rust (``hessian_structure`` / ``hessian_values``):
    every elastic term, the couplings, the repulsion over its current candidates and,
    with ``thickness``, the curvature Σ λᵢ∇²dᵢ of the contact constraints, on a
    structure fixed at the start (the elastic elements, the couplings, the repulsion
    candidates and every constraint pair). A repulsion pair that becomes active later
    and lies outside it enters through its gradient only. ``repulsion_curvature`` /
    ``constraint_curvature``: whether the repulsion's −k(δ − d)∇²d part and the
    constraints' Σ λᵢ∇²dᵢ are in (default :data:`REPULSION_CURVATURE`,
    :data:`CONSTRAINT_CURVATURE`: off, see there).

    With ``thickness`` (one per panel) the problem has one constraint per
    :func:`contact_pairs` pair, d ≥ (t_a + t_b)/2, with the exact Jacobian ∇d, and, with
    ``edge_contact`` (default :data:`EDGE_CONTACT`), one per :func:`edge_contact_pairs`
    pair after them, the same for two edges."""

    def __init__(
        self,
        sim: _core.ShellSimulation,
        thickness: Sequence[float] | None = None,
        repulsion_curvature: bool | None = None,
        constraint_curvature: bool | None = None,
        edge_contact: bool | None = None,
    ) -> None:
        self.sim = sim
        self.n = sim.n_vertices
        self.curvature = REPULSION_CURVATURE if repulsion_curvature is None else repulsion_curvature
        self.constraint_curvature = (
            CONSTRAINT_CURVATURE if constraint_curvature is None else constraint_curvature
        )
        x = np.asarray(sim.positions)
        none: tuple[np.ndarray, np.ndarray] = np.zeros((0, 2), dtype=np.int64), np.zeros(0)
        reach = CONTACT_REACH * sim.mean_edge_length
        self.pairs, self.gaps = none if thickness is None else contact_pairs(sim, thickness, reach)
        edges = EDGE_CONTACT if edge_contact is None else edge_contact
        self.edge_pairs, edge_gaps = (
            edge_contact_pairs(sim, thickness, reach) if thickness is not None and edges else none
        )
        if thickness is not None:
            # the same pairs carry the edge–edge repulsion, so that edges resting on
            # each other are in equilibrium of the potential (kept for the polish)
            sim.set_edge_repulsion(self.edge_pairs)
        self.gaps = np.concatenate([self.gaps, edge_gaps])
        self.m = len(self.pairs) + len(self.edge_pairs)
        _, pair_ids, _ = sim.pair_distances(self.pairs, x)
        _, edge_ids, _ = sim.edge_pair_distances(self.edge_pairs, x)
        ids = np.concatenate([pair_ids.reshape(-1, 4), edge_ids.reshape(-1, 4)])
        self._jac_rows = np.repeat(np.arange(self.m), 12)
        self._jac_cols = (3 * ids[:, :, None] + np.arange(3)).reshape(-1)
        self.rows, self.cols = sim.hessian_structure(self.pairs, self.edge_pairs)
        self._key: bytes | None = None
        self._value: tuple[float, np.ndarray] | None = None
        self._pair_key: bytes | None = None
        self._pair_value: tuple[np.ndarray, np.ndarray] | None = None
        self.evaluations = 0
        self.rejected = 0
        self.impacts = 0  # trial points rejected by the CCD only
        self.iterations = 0
        # The last accepted iterate (IPOPT evaluates the accepted trial point last before
        # calling intermediate) and the last point that passed _eval.
        self._accepted = x.ravel().copy()
        self._last_ok = self._accepted
        self.dropped = 0  # most active repulsion pairs outside the structure at once
        self.progress: Callable[[dict[str, Any]], Any] | None = None

    def _eval(self, x: np.ndarray) -> tuple[float, np.ndarray]:
        from .nlp import EvaluationError

        key = x.tobytes()
        if key != self._key:
            self._key = key
            self.evaluations += 1
            self.sim.set_positions(x.reshape(-1, 3))
            try:
                crossing = self.sim.refresh_contact() > 0
            except ValueError:  # the broad phase's bounded list overflowed: far off
                crossing = True
            if not crossing and key != self._accepted.tobytes():
                # Intersection-free at x is not enough: the straight path from the
                # last accepted iterate must not pass through another panel either.
                toi = self.sim.time_of_impact(self._accepted.reshape(-1, 3), x.reshape(-1, 3))
                crossing = toi < 1.0
                self.impacts += int(crossing)
            if crossing:
                self._value = None
            else:
                self._value = (float(self.sim.potential()), self.sim.gradient().ravel())
        if self._value is None:
            self.rejected += 1
            raise EvaluationError("panels cross")
        self._last_ok = x.copy()
        return self._value

    def objective(self, x: np.ndarray) -> float:
        return self._eval(x)[0]

    def _distances(self, x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        key = x.tobytes()
        if key != self._pair_key or self._pair_value is None:
            self._pair_key = key
            y = x.reshape(-1, 3)
            d, _, grad = self.sim.pair_distances(self.pairs, y)
            if len(self.edge_pairs):
                de, _, ge = self.sim.edge_pair_distances(self.edge_pairs, y)
                d, grad = np.concatenate([d, de]), np.concatenate([grad.reshape(-1), ge.reshape(-1)])
            self._pair_value = (d, grad.reshape(-1))
        return self._pair_value

    def constraints(self, x: np.ndarray) -> np.ndarray:
        return self._distances(x)[0].copy()

    def jacobianstructure(self) -> tuple[np.ndarray, np.ndarray]:
        return self._jac_rows, self._jac_cols

    def jacobian(self, x: np.ndarray) -> np.ndarray:
        return self._distances(x)[1].copy()

    def gradient(self, x: np.ndarray) -> np.ndarray:
        return self._eval(x)[1].copy()

    def hessianstructure(self) -> tuple[np.ndarray, np.ndarray]:
        return self.rows, self.cols

    def hessian(self, x: np.ndarray, lagrange: np.ndarray | None, obj_factor: float) -> np.ndarray:
        self._eval(x)  # the repulsion candidates belong to x
        use = self.m and lagrange is not None and self.constraint_curvature
        lam = np.asarray(lagrange, dtype=float) if use else None
        values, dropped = self.sim.hessian_values(
            x.reshape(-1, 3), lam, float(obj_factor), self.curvature
        )
        self.dropped = max(self.dropped, int(dropped))
        return values

    def intermediate(
        self,
        alg_mod: int,
        iter_count: int,
        obj_value: float,
        inf_pr: float,
        inf_du: float,
        *args: Any,
    ) -> bool:
        self.iterations = int(iter_count)
        self._accepted = np.array(self._last_ok, dtype=float)
        if self.progress is not None:
            keep = self.progress(
                {
                    "stage": "shell",
                    "iteration": int(iter_count),
                    "objective": float(obj_value),
                    "infeasibility": float(inf_pr),
                    "dual_infeasibility": float(inf_du),
                }
            )
            return keep is not False
        return True


# Bound on each IPOPT solve of the static phase (CPU seconds, IPOPT's max_cpu_time; the
# case studies take 1-15 s).
STATIC_MAX_SECONDS = 300.0


def _static_message(status: int, message: str, max_iter: int, max_seconds: float) -> str:
    """IPOPT's message, with what to change where the solve hit one of its bounds."""
    hint = {
        -1: f"iteration limit max_iter={max_iter} reached: raise it (static_settle(max_iter=...))"
        " or check the supports and couplings (a nearly free mechanism converges slowly)",
        -4: f"time limit of {max_seconds:g} CPU s reached: raise it (static_settle(max_seconds=...))"
        " or use a coarser mesh",
        -13: "every trial point crossed another panel: the start is too close to a crossing;"
        " a larger overlap offset or more relaxation steps (shell.max_steps) give it room",
    }.get(status)
    return f"{message} ({hint})" if hint else message


# Initial barrier parameter of the contact phase, in units of the scaled objective
# (gradients in reactions): each of the ~10⁴ contact constraints adds μ/slack to the
# forces. IPOPT's default 0.1, at slacks of ~1 mm, outweighed the elastic forces
# ~10⁴-fold (the pentafoil's energy rose from 52 kJ to 10 MJ in the first step). The
# case studies converge from 1e-10 to 1e-6 (1e-4 fails the gridshell, 1e-12 the
# pentafoil); 1e-8 sits in the middle and took the fewest iterations overall.
CONTACT_MU_INIT = 1e-8
# IPOPT starts every slack at least slack_bound_push (default 0.01, in m here) off its
# bound: with faces a millimetre apart the start was up to 9 mm infeasible, and IPOPT's
# first steps went to restoring it. A thousandth of the smallest contact gap keeps a
# start whose faces are apart feasible.
CONTACT_SLACK_PUSH = 1e-3


def _solve_static(
    sim: _core.ShellSimulation,
    thickness: Sequence[float] | None,
    max_iter: int,
    options: dict[str, Any],
    progress: Callable[[dict[str, Any]], Any] | None = None,
    max_seconds: float = STATIC_MAX_SECONDS,
    edge_contact: bool | None = None,
) -> dict[str, Any]:
    """One IPOPT solve of :class:`_StaticProblem` from the current positions (through
    the adapter every solve uses); returns the solution x with IPOPT's status and the
    problem's counters."""
    from . import nlp

    scale = _force_scale(sim)
    prob = _StaticProblem(sim, thickness, edge_contact=edge_contact)
    prob.progress = progress
    flat = np.asarray(sim.positions, dtype=float).ravel().copy()
    fixed = np.repeat(np.asarray(sim.fixed, dtype=bool), 3)
    lb = np.where(fixed, flat, -1e20)
    ub = np.where(fixed, flat, 1e20)
    tol = max(STATIC_TOL, _force_floor(sim) / scale)
    opts = {
        "hessian_approximation": "exact",
        "obj_scaling_factor": 1.0 / scale,  # gradients in units of the reactions
        "nlp_scaling_method": "none",
        "tol": tol,
        "acceptable_tol": 10 * tol,
        "max_iter": int(max_iter),
        "max_cpu_time": float(max_seconds),
        "print_level": 0,
        "sb": "yes",
        **(
            {"mu_init": CONTACT_MU_INIT, "slack_bound_push": CONTACT_SLACK_PUSH * float(prob.gaps.min())}
            if prob.m
            else {}
        ),
        **options,
    }
    cl = np.asarray(prob.gaps, dtype=float) if prob.m else np.zeros(0)
    out = nlp.solve(prob, flat, lb, ub, cl, np.full(prob.m, 1e20), opts, stage="shell")
    message = _static_message(out.status, out.message, int(max_iter), float(max_seconds))
    return {
        "x": out.x,
        "status": out.status,
        "message": message,
        "iterations": prob.iterations,
        "evaluations": prob.evaluations,
        "rejected": prob.rejected,
        "impacts": prob.impacts,
        "contact_pairs": prob.m,
        "edge_pairs": len(prob.edge_pairs),
        "hessian_nonzeros": len(prob.rows),
        "hessian_dropped": prob.dropped,
    }


# The static solve's default method: "newton" (Rust, log-barrier contact, see
# _newton_settle) or "ipopt" (contact rows, then a polish; _ipopt_settle).
STATIC_METHOD = "newton"
# Width d̂ of the contact barrier as a fraction of each pair's gap (t_a + t_b)/2: the
# barrier acts on d < gap + d̂ and is infinite at d = gap. Half the repulsion's default
# margin (a tenth of the thickness), so that a light contact rests on the repulsion, as
# in the IPOPT path, and the barrier only takes over where the repulsion would let the
# faces through.
BARRIER_WIDTH = 0.05
# Newton iterations of the static solve (the case studies take 5-60).
# 1000, not 200: the braided strips 0.21-0.23 m apart descend monotonically from a start
# 6x their rest energy and need 200-210 iterations (docs/shell-solver.md, "The braid").
NEWTON_MAX_ITER = 1000
# Whether the Newton matrix has the repulsion's full Hessian (its −k(δ − d)∇²d part is
# indefinite per pair, but the assembled Hessian at a stable rest state is positive
# definite, and the diagonal shift handles the iterates where it is not).
NEWTON_REPULSION_CURVATURE = True
# Whether a Newton direction whose step the time of impact cuts short is solved again
# with the contacts that step reaches (crates/shell/src/newton.rs, docs/shell-solver.md
# "Contacts ahead"): 770 -> 570 Newton iterations over five braids of tests/woven.py,
# gridshell 82 -> 76, the basket weave 22 -> 28.
NEWTON_CONTACTS_AHEAD = True


# Whether the barrier's edge pairs are every edge pair of different panels within its
# candidate range, taken anew every Newton iteration (ShellSimulation.set_barrier
# follow_edges), beside the boundary pairs of edge_contact_pairs.
FOLLOW_EDGES = True


def _newton_settle(
    sim: _core.ShellSimulation,
    thickness: Sequence[float] | None,
    max_iter: int,
    progress: Callable[[dict[str, Any]], Any] | None,
    edge_contact: bool | None,
) -> dict[str, Any]:
    """One Newton solve (``ShellSimulation.static_newton``, crates/shell/src/newton.rs)
    from the current positions on the potential plus the log-barrier contact
    (contact/barrier.rs): vertex–triangle pairs of different panels, the boundary
    edge pairs of :func:`edge_contact_pairs` (which also carry the edge–edge repulsion,
    as in the IPOPT path) and, with :data:`FOLLOW_EDGES`, every edge pair of different
    panels in range, taken anew as the panels move; infinite at d = (t_a + t_b)/2. The sim keeps the barrier
    afterwards, so its potential, forces and residual are those of the model solved."""
    reach = CONTACT_REACH * sim.mean_edge_length
    edges = EDGE_CONTACT if edge_contact is None else edge_contact
    edge_pairs = np.zeros((0, 2), np.int64)
    if thickness is not None and edges:
        edge_pairs = edge_contact_pairs(sim, thickness, reach)[0]
    sim.set_edge_repulsion(edge_pairs)
    if thickness is None:  # the potential alone, its steps only kept from crossing
        sim.clear_barrier()
    else:
        sim.set_barrier([float(t) for t in thickness], BARRIER_WIDTH, edge_pairs=edge_pairs,
                        follow_edges=FOLLOW_EDGES and edges)
    scale = _force_scale(sim)
    tol = max(STATIC_TOL, _force_floor(sim) / scale) * scale

    def poll(it: dict[str, Any]) -> bool:
        if stop_reason() is not None:
            return False
        if progress is None:
            return True
        return progress({"stage": "shell", "objective": it["energy"], **it}) is not False

    out = sim.static_newton(int(max_iter), float(tol), poll, NEWTON_REPULSION_CURVATURE,
                            NEWTON_CONTACTS_AHEAD)
    inside = np.zeros((0, 2), np.int64)
    if FOLLOW_EDGES and edges and thickness is not None and out["status"] == "converged":
        inside = _edge_pairs_inside(sim, thickness)
    if len(inside):
        # Edge pairs that started inside their gap (the settle parts the faces at the
        # vertices only) kept their lowered barrier offsets, and nothing opened them (the
        # star of six chords rested with faces 2.5 mm through each other): as the
        # vertex–face repulsion does for its pairs, the edge repulsion opens them.
        sim.set_edge_repulsion(np.unique(np.concatenate([edge_pairs, inside]), axis=0))
        more = sim.static_newton(int(max_iter) - int(out["iterations"]), float(tol), poll,
                                 NEWTON_REPULSION_CURVATURE, NEWTON_CONTACTS_AHEAD)
        out = _continued(out, more)
    # The tolerance is relative to the reactions at the start; where they fell on the
    # way (a start far from equilibrium), go on to a tenth of the final one.
    for _ in range(3):
        final = at_rest_tolerance(sim)
        if out["status"] != "converged" or out["residual"] <= 0.5 * final:
            break
        more = sim.static_newton(int(max_iter) - int(out["iterations"]), 0.1 * final, poll,
                                 NEWTON_REPULSION_CURVATURE, NEWTON_CONTACTS_AHEAD)
        if more["status"] == "stalled" and more["residual"] <= tol:
            # the tighter tolerance is below what the forces resolve (their round-off);
            # the first one is still met
            more["status"] = "converged"
        out = _continued(out, more)
    messages = {
        "converged": "Newton: residual below the tolerance",
        "max_iterations": f"Newton: iteration limit max_iter={max_iter} reached: raise it "
        "(static_settle(max_iter=...)) or check the supports and couplings (a nearly free "
        "mechanism converges slowly)",
        "line_search_failed": "Newton: no step length lowered the potential (every trial "
        "point crossed another panel or rose): a larger overlap offset or more relaxation "
        "steps (shell.max_steps) give it room",
        "factorisation_failed": "Newton: the Hessian could not be made positive definite",
        "stopped": "Newton: stopped",
    }
    status = str(out["status"])
    if status == "stalled":
        messages["stalled"] = (
            f"Newton: stalled: no progress in {out['stall_window']} iterations (the potential "
            f"not lower by more than its round-off, the residual not lower) at residual "
            f"{out['residual']:.3g} N > tolerance {tol:.3g} N after {out['iterations']} "
            f"iterations; largest net forces {_largest_forces(sim)}. "
            + (
                f"That is within the forces' round-off (below 1e-6 of the reactions, {scale:.3g} N): "
                "the tolerance is below what they resolve"
                if out["residual"] <= 1e-6 * scale
                else "A contact pressed harder than the panels can balance does this: check the "
                "supports and couplings of the panels named, give the overlaps there a larger "
                "offset, or refine the mesh there"
            )
        )
    return {**out, "x": np.asarray(sim.positions, dtype=float).ravel(), "status_name": status,
            "message": messages.get(status, status), "edge_pairs": len(edge_pairs)}


def _continued(out: dict[str, Any], more: dict[str, Any]) -> dict[str, Any]:
    """The report of a Newton solve ``more`` that went on from ``out``: its status and
    state, the counts of both."""
    more["iterations"] += out["iterations"]
    for k in ("evaluations", "rejected", "impact_limited", "projected", "shifted", "rescued",
              "factorisations", "structures", "ahead_pairs"):
        more[k] += out[k]
    more["residual_before"] = out["residual_before"]
    return more


def _edge_pairs_inside(sim: _core.ShellSimulation, thickness: Sequence[float]) -> np.ndarray:
    """Edge pairs (k, 2) of different panels closer than their gap (t_a + t_b)/2."""
    near, gaps = edge_contact_pairs(sim, thickness, 2.0 * max(thickness), interior=True)
    if not len(near):
        return near
    d, _, _ = sim.edge_pair_distances(near)
    return near[np.asarray(d) < gaps]


def _largest_forces(sim: _core.ShellSimulation, most: int = 3) -> str:
    """Where the residual is: the free vertices with the largest net force, with their
    panel, position (m) and force (N)."""
    f = np.linalg.norm(np.asarray(sim.forces(), dtype=float), axis=1)
    panels = np.asarray(sim.current_mesh().vertex_panels)
    x = np.asarray(sim.positions, dtype=float)
    top = np.argsort(-f, kind="stable")[:most]
    return "; ".join(
        f"panel {int(panels[v])} vertex {int(v)} at ({x[v, 0]:.3f}, {x[v, 1]:.3f}, {x[v, 2]:.3f}) m: "
        f"{f[v]:.3g} N"
        for v in top
    )


def static_settle(
    sim: _core.ShellSimulation,
    thickness: Sequence[float] | None = None,
    *,
    method: str | None = None,
    max_iter: int | None = None,
    max_seconds: float = STATIC_MAX_SECONDS,
    progress: Callable[[dict[str, Any]], Any] | None = None,
    edge_contact: bool | None = None,
    **options: Any,
) -> dict[str, Any]:
    """Static equilibrium of the shells from the current, intersection-free positions.

    ``method`` (default :data:`STATIC_METHOD`): ``"newton"`` — Newton's method in Rust on
    the potential plus a log-barrier contact energy (:func:`_newton_settle`; needs
    ``thickness``; at most ``max_iter`` iterations, default :data:`NEWTON_MAX_ITER`), or
    ``"ipopt"`` — the two IPOPT solves below (``max_iter`` default 150, ``max_seconds``
    and IPOPT ``options``). Without ``thickness`` the Newton solve has no barrier (the
    potential alone, steps kept from crossing). Same return fields either way
    (``status`` is 0 for a converged Newton solve, −1 at its iteration limit, −2 for a
    failed line search or factorisation, −3 stopped, −4 stalled — no progress in
    ``stall_window`` iterations, crates/shell/src/newton.rs; ``status_name`` names it,
    ``message`` says where the largest forces are); either
    leaves ``sim`` at the solution if it is accepted, else at the starting positions.
    The Newton path leaves the barrier set on ``sim`` (its residual is the model's)."""
    method = STATIC_METHOD if method is None else method
    if method == "ipopt":
        return _ipopt_settle(
            sim, thickness, max_iter=150 if max_iter is None else max_iter, max_seconds=max_seconds,
            progress=progress, edge_contact=edge_contact, **options,
        )
    if method != "newton":
        raise ValueError(f"static_settle: method must be 'newton' or 'ipopt', got {method!r}")
    if options:
        raise ValueError(f"static_settle(method='newton') takes no IPOPT options, got {sorted(options)}")
    start = time.perf_counter()
    x0 = np.asarray(sim.positions, dtype=float).copy()
    sim.set_positions(x0)
    if sim.refresh_contact():
        raise ValueError("static_settle needs intersection-free positions")
    before = float(sim.residual())
    out = _newton_settle(sim, thickness, NEWTON_MAX_ITER if max_iter is None else max_iter, progress, edge_contact)
    ok = out["status_name"] == "converged" and sim.intersection_count() == 0
    if not ok:  # as the IPOPT path: back to the start
        sim.set_positions(x0)
        sim.refresh_contact()
    residual = float(sim.residual())
    tolerance = at_rest_tolerance(sim)
    codes = {"converged": 0, "max_iterations": -1, "line_search_failed": -2,
             "factorisation_failed": -2, "stopped": -3, "stalled": -4}
    return {
        "ok": ok,
        "method": "newton",
        "status": codes.get(out["status_name"], -2),
        "status_name": out["status_name"],
        "message": out["message"],
        "iterations": int(out["iterations"]),
        "evaluations": int(out["evaluations"]),
        "rejected": int(out["rejected"]),
        "impacts": int(out["impact_limited"]),
        "contact_pairs": int(out["contact_pairs"]),
        "active_pairs": int(out["active_pairs"]),
        "edge_pairs": int(out["edge_pairs"]),
        "hessian_nonzeros": int(out["matrix_nonzeros"]),
        "hessian_dropped": 0,
        "projected": int(out["projected"]),
        "shifted": int(out["shifted"]),
        "rescued": int(out["rescued"]),
        "lowered_pairs": int(out["lowered_pairs"]),
        "structures": int(out["structures"]),
        "factorisations": int(out["factorisations"]),
        "ahead_pairs": int(out["ahead_pairs"]),
        "rust_seconds": dict(out["seconds"]),
        "seconds": time.perf_counter() - start,
        "residual_before": before,
        "residual": residual,
        "tolerance": tolerance,
        "at_rest": residual <= tolerance,
    }


def _ipopt_settle(
    sim: _core.ShellSimulation,
    thickness: Sequence[float] | None = None,
    *,
    max_iter: int = 150,
    max_seconds: float = STATIC_MAX_SECONDS,
    progress: Callable[[dict[str, Any]], Any] | None = None,
    edge_contact: bool | None = None,
    **options: Any,
) -> dict[str, Any]:
    """Minimises the shell's potential (elastic + couplings + repulsion + gravity) over
    the free vertices from the current, intersection-free positions with IPOPT (Newton
    steps, Hessian as in :class:`_StaticProblem`), rejecting every trial point where
    panels cross, in two solves:

    1. *contact*: with the panels' ``thickness`` (one per panel), every (vertex,
       triangle of another panel) pair within :data:`CONTACT_REACH` edge lengths is a
       constraint d ≥ (t_a + t_b)/2 (faces not overlapping). The potential alone gives
       Newton no warning of contacts the step is about to make: its steps drove vertices
       centimetres deep into the stiff repulsion, and the line search cut them ~10³-fold
       (pentafoil: 200 iterations, not converged). The linearised constraints stop the
       step at the faces. With ``edge_contact`` (default :data:`EDGE_CONTACT`) boundary
       edges of different panels are held (t_a + t_b)/2 apart too
       (:func:`edge_contact_pairs`). ``max_iter``: the case studies take 20–70 iterations.
    2. *polish*: without the constraints (at most 30 iterations), from the first
       solve's solution. Its barrier leaves forces μ/slack on every pair, above the
       at-rest tolerance of light structures; without it the solution is the potential's
       own equilibrium (0–4 iterations).

    Leaves ``sim`` at the solution if it is accepted, else at the starting positions.
    ``progress`` is called every IPOPT iteration with {"stage": "shell", "iteration",
    "objective" (J), "infeasibility" (m), "dual_infeasibility"}; returning False stops.
    ``max_seconds`` bounds each solve's CPU time (IPOPT's max_cpu_time); at either bound
    the message says which and what to change. ``options`` go to IPOPT (both solves).

    Returns {"ok", "status", "message", "iterations", "evaluations", "rejected", "impacts"
    (of the rejected, those whose path from the last iterate had a time of impact < 1),
    "contact_pairs" (all constraints), "edge_pairs" (of them edge–edge), "hessian_nonzeros",
    "hessian_dropped", "seconds", "residual_before", "residual",
    "tolerance", "at_rest"} (counts summed over both solves, status and message of the
    last): ``ok`` when both IPOPT solves succeeded (status 0/1) and the exhaustive check
    finds no crossing."""
    start = time.perf_counter()
    sim.clear_barrier()  # the IPOPT path's potential has the repulsion only
    x0 = np.asarray(sim.positions, dtype=float).copy()
    sim.set_positions(x0)
    if sim.refresh_contact():
        raise ValueError("static_settle needs intersection-free positions")
    before = float(sim.residual())
    solves: list[dict[str, Any]] = []
    ok = True
    for phase_thickness, limit in ((thickness, max_iter), (None, 30)):
        if phase_thickness is None and solves and solves[-1]["contact_pairs"] == 0:
            break  # the first solve had no constraints: it was the polish
        out = _solve_static(sim, phase_thickness, limit, options, progress, max_seconds, edge_contact)
        solves.append(out)
        x = out["x"]
        ok = out["status"] in (0, 1) and bool(np.all(np.isfinite(x)))
        if ok:
            sim.set_positions(x.reshape(-1, 3))
            ok = sim.refresh_contact() == 0 and sim.intersection_count() == 0
        if not ok:
            break
    if not ok:
        sim.set_positions(x0)
        sim.refresh_contact()
    residual = float(sim.residual())
    tolerance = at_rest_tolerance(sim)
    total = {k: sum(s[k] for s in solves) for k in ("iterations", "evaluations", "rejected", "impacts")}
    return {
        "ok": ok,
        "method": "ipopt",
        "status": solves[-1]["status"],
        "message": solves[-1]["message"],
        **total,
        "contact_pairs": solves[0]["contact_pairs"],
        "edge_pairs": solves[0]["edge_pairs"],
        "hessian_nonzeros": solves[0]["hessian_nonzeros"],
        "hessian_dropped": max(s["hessian_dropped"] for s in solves),
        "seconds": time.perf_counter() - start,
        "residual_before": before,
        "residual": residual,
        "tolerance": tolerance,
        "at_rest": residual <= tolerance,
    }


def run_shell_stage(
    design: Design,
    stage: StageResult,
    mode: str = "auto",
    progress: Callable[[dict[str, Any]], Any] | None = None,
    max_steps: int | None = None,
) -> dict[str, Any]:
    """The pipeline's shell stage after Stage III: mesh the rods, and where panels cross
    (or with ``mode="always"``) relax the shells until no crossing pair is left, then
    solve for static equilibrium from there (:func:`static_settle`).

    Returns the ``stages.shell`` dict of result.json, or raises ShellNotConvergedError
    (with the partial geometry) when crossings remain after the step limit or the
    intersection-free shells could not be brought to rest."""
    mesh = build_mesh(rod_panels(design, stage))
    materials = [
        ShellMaterial(p.material.E, p.material.nu, p.thickness, p.material.rho) for p in design.panels
    ]
    gravity = (0.0, 0.0, -9.81) if design.gravity else None
    # The rod's shape holds its couplings exactly; the mesh of it holds them up to its
    # rounding of the rod (rod_couplings), which is no energy of the design: without a
    # relaxation the shell's energies are the mesh's alone.
    sim = simulation(mesh, materials, gravity=gravity, require_rest=False)
    thickness = [m.thickness for m in materials]
    _check_supports_apart(design, mesh, sim, thickness)
    initial = sim.intersection_count()
    # Faces, not mid-surfaces: panels closer than their half-thicknesses go to the shell
    # stage too (its thickness-aware repulsion and contact constraints part the faces).
    thin = _thin_places(design, mesh.vertices, mesh.triangles, mesh.triangle_panels, thickness,
                        fixed=np.asarray(sim.fixed, dtype=bool))
    if initial == 0 and not thin and mode != "always":
        return _stage_dict(
            design, stage, mesh, _result(sim, mesh, 0.0, converged=True), initial, ran=False, sim=sim
        )
    sim = simulation(
        mesh,
        materials,
        couplings=rod_couplings(design, stage, mesh),
        gravity=gravity,
        positions=snap_to_rod_points(design, stage, mesh),
        require_rest=False,
    )
    # a start the wrong way round would have to pass through itself to reach the offset
    _check_orders(design, stage, mesh, sim, start=True)
    limit = int(max_steps or design.shell.max_steps or step_budget(mesh))
    start = time.perf_counter()

    # Bounded time: the run stops at the step budget, or earlier once the number of
    # crossing pairs has not fallen for a fifth of it (the pushes are then held by the
    # elastic forces and the couplings, and more steps do not help).
    stall = max(1000, limit // 5)
    track = {"best": initial, "at": 0, "stalled": False}

    def report(rep: dict[str, Any]) -> bool:
        if rep["step"] % 50:  # every step only polls for a stop (Ctrl-C within a step)
            return stop_reason() is None
        n, step = rep["crossing_pairs"], rep["step"]
        if n < track["best"]:
            track.update(best=n, at=step)
        elif n > 0 and step - track["at"] >= stall:
            track["stalled"] = True
            return False
        if progress is not None:
            return bool(progress({"stage": "shell", "step": step, "intersections": n}) is not False)
        return True

    try:
        sim.run(limit, 1, report)
        failed = sim.intersection_count() > 0
    except _core.ShellNotConverged:
        failed = True
    if failed:
        result = _result(sim, mesh, time.perf_counter() - start, converged=False)
        why = (
            f"no fewer for the last {result.steps - track['at']} steps"
            if track["stalled"]
            else f"the step budget of {limit} steps"
        )
        raise ShellNotConvergedError(
            f"{result.intersections} crossing triangle pairs remain after {result.steps} steps "
            f"({why}): {_describe_sites(design, stage, result.intersection_sites)}",
            result,
            hint="Stage III leaves these panels through each other across their width, further "
            "than the contour pushes can part them against the panels' stiffness and the "
            "couplings. Give the overlaps named a larger offset, move their handles (or the "
            "supports) so that the panels meet less steeply, or change the edge count; "
            "shell.max_steps raises the budget.",
        ) from None
    before = float(sim.residual())
    settle, static = settle_and_solve(sim, thickness, limit, stall, progress)
    result = _result(sim, mesh, time.perf_counter() - start, converged=static["at_rest"])
    thin = _thin_places(design, result.vertices, result.triangles, result.triangle_panels, thickness,
                        fixed=np.asarray(sim.fixed, dtype=bool))
    faces = f"the faces of {_places(thin)} are closer than the panels' half-thicknesses" if thin else ""
    faces_hint = (
        "Give the overlaps at those places a larger offset, or make the panels there thinner; "
        "stages.shell.min_clearance must be positive."
    )
    if not static["at_rest"]:
        raise ShellNotConvergedError(
            f"the panels are intersection-free after {result.steps} steps but not at rest: "
            f"residual {result.residual:.3g} N > {static['tolerance']:.3g} N after the static "
            f"solve ({static['method']} status {static['status']}: {static['message']}, "
            f"{static['iterations']} iterations)" + (f"; {faces}" if thin else ""),
            result,
        )
    if thin:
        raise ShellNotConvergedError(
            f"the shells are intersection-free after {result.steps} steps but {faces}",
            result,
            hint=faces_hint,
        )
    _check_orders(design, stage, mesh, sim, start=False)
    out = _stage_dict(design, stage, mesh, result, initial, ran=True, sim=sim)
    out.update(
        residual_before=before,  # N, at the first intersection-free state
        settle=settle,  # the damped settle between the two (see settle_contact)
        residual_tolerance=static["tolerance"],  # N, see at_rest_tolerance
        at_rest=True,
        static={
            k: static[k]
            for k in (
                "method",
                "status",
                "message",
                "iterations",
                "evaluations",
                "rejected",
                "contact_pairs",
                "edge_pairs",
                "hessian_nonzeros",
                "seconds",
            )
        }
        # Newton iterations solved again after a failed line search (RESCUE_SHIFTS)
        | {"rescued": int(static.get("rescued", 0))}
        # the first static solve, where it failed and this one started from a more
        # relaxed state (RETRY_SETTLE)
        | ({"retried": static["retried"]} if "retried" in static else {}),
    )
    return out


# The damped settle after the resolution phase runs in windows of this many Newmark steps
# and stops at the end of the first one without crossings in which the faces are apart
# (see settle_contact).
SETTLE_WINDOW = 20
# Damped steps taken before the static solve is tried a second time (run_shell_stage).
RETRY_SETTLE = 10 * SETTLE_WINDOW
# At most this many settle steps before the static solve: where the faces are not apart
# by then, more explicit steps (~5 ms each on a star of eight chords) cost more than the
# Newton iterations they save; the static solve opens the pairs still inside their gap.
# Without the cap the star of eight settled 3348 steps (17 s), then took 325 Newton
# iterations (47 s); with it 400 steps and 258 iterations (31 s). Of the 79 other
# variants whose shell stage ran (benchmarks/variants.py and --wide) two settled longer:
# the braid with 6 inversions (820 steps; now 172 iterations instead of 203, 2475.5 J
# against 2472.2 J) and the triaxial weave at 25 edges (460; 123 iterations instead of
# 119, the same 18355.6 J); the others stop at faces apart within 400 steps, unchanged.
SETTLE_MOST = 20 * SETTLE_WINDOW


def _faces_apart(sim: _core.ShellSimulation, thickness: Sequence[float]) -> bool:
    """Whether every (vertex, triangle of another panel) pair within the static solve's
    reach is at least its contact gap apart: its contact constraints hold at the start."""
    pairs, gaps = contact_pairs(sim, thickness, CONTACT_REACH * sim.mean_edge_length)
    d, _, _ = sim.pair_distances(pairs)
    return bool(np.all(d >= gaps))


def settle_and_solve(
    sim: _core.ShellSimulation,
    thickness: Sequence[float],
    limit: int,
    stall: int,
    progress: Callable[[dict[str, Any]], Any] | None = None,
) -> tuple[dict[str, Any], dict[str, Any]]:
    """From the resolution phase's first intersection-free state: the damped settle
    (``settle_contact``), then the static solve, tried once more from a start relaxed
    RETRY_SETTLE steps further if it does not reach rest and the step budget ``limit``
    allows. Returns the settle's and the static solve's reports."""
    # within the budget, the resolution phase's stall window and SETTLE_MOST
    settle = settle_contact(sim, thickness, min(limit - sim.steps, stall, SETTLE_MOST))
    static = static_settle(sim, thickness, progress=progress)
    if not static["at_rest"] and limit > sim.steps and stop_reason() is None:
        # Once more from a start relaxed by RETRY_SETTLE damped steps more (the faces
        # kept apart): a Newton solve that stalled or whose line search failed against
        # a contact from the first faces-apart state (the braid 0.24 m apart at 25
        # edges) starts elsewhere.
        first = static
        extra = min(limit - sim.steps, RETRY_SETTLE)
        more = settle_contact(sim, thickness, extra, least=extra)
        settle = {**settle, "steps": settle["steps"] + more["steps"], "residual": more["residual"],
                  "energy": more["energy"]}
        static = static_settle(sim, thickness, progress=progress)
        static["retried"] = {"status": first["status"], "iterations": first["iterations"]}
        if not static["at_rest"]:
            static["message"] = f"{static['message']} (also from a start relaxed {more['steps']} steps more)"
    return settle, static


def settle_contact(
    sim: _core.ShellSimulation, thickness: Sequence[float], most: int, least: int = 0
) -> dict[str, Any]:
    """Damped Newmark steps (repulsion and contour pushes on) from the first
    intersection-free state of the resolution phase, before the static solve.

    The pushes stop the moment the mid-surfaces no longer cross: at that state the
    panels are strained far from their shape (the pentafoil at 0.8x offsets: 2.0 MJ
    against 19 kJ, 8.5·10⁶ N) and their faces still overlap (the twisted truss at 1.6x
    offsets: 108 contact pairs up to 1.9 mm too close), so the static solve's contact
    constraints start infeasible (the log barrier needs them to hold). The explicit
    relaxation parts the faces cheaply (1-3 ms a
    step) until the faces are apart: it stops at the end of the first window of
    :data:`SETTLE_WINDOW` steps without crossings in which every static-solve contact
    pair is at least its gap apart, or after ``most`` steps; where the last window ends
    with panels crossing (or a step fails), it goes back to the last intersection-free
    state. It used to go on until the potential fell by less than 5 % over 100 steps
    (the trefoil: 500 steps, 52 kJ → 1.2 kJ): over the case studies, their near variants
    and the woven designs the Newton solve reached the same equilibria from the first
    faces-apart state, with 0–40 more iterations where the settle had saved some, and
    at 20–40 steps per Newton iteration's cost the early stop was as fast or faster in
    all but one (docs/shell-solver.md). ``least``: steps taken before the faces-apart
    state may end it (a second try of the static solve starts from a more relaxed one).

    Returns {"steps", "residual" (N), "energy_before", "energy" (J, the potential)}."""
    saved = np.asarray(sim.positions, dtype=float).copy()
    start_energy = float(sim.potential())
    steps = 0
    most = max(int(most), 0)
    while steps < most:
        try:
            for _ in range(min(SETTLE_WINDOW, most - steps)):
                report = sim.step()
        except ValueError:  # diverged or the broad phase overflowed: keep the last good state
            break
        steps = min(steps + SETTLE_WINDOW, most)
        if report["crossing_pairs"] > 0 or sim.intersection_count() > 0:
            continue
        if _faces_apart(sim, thickness):
            saved = np.asarray(sim.positions, dtype=float).copy()
            if steps >= least:
                break
        elif steps < least:
            continue  # on the way to a more relaxed start: only a faces-apart state is kept
        else:
            saved = np.asarray(sim.positions, dtype=float).copy()
    sim.set_positions(saved)
    sim.refresh_contact()
    return {
        "steps": steps,
        "residual": float(sim.residual()),
        "energy_before": start_energy,
        "energy": float(sim.potential()),
    }


def step_budget(mesh: _core.ShellMesh) -> int:
    """Newmark steps the resolution phase may take: 20 per vertex of the mesh's longest
    panel (a contour push moves a vertex by at most h₀ per step, so parting panels takes
    a number of steps that grows with the length to clear in mesh edges), at least 2000
    and at most 20000 (the former fixed limit)."""
    longest = max(mesh.panel(k)["vertex_count"] for k in range(mesh.n_panels))
    return int(min(max(20 * longest, 2000), 20000))


def _thin_pairs(
    vertices: np.ndarray,
    triangles: np.ndarray,
    tri_panels: np.ndarray,
    thickness: Sequence[float],
    only: tuple[np.ndarray, np.ndarray] | None = None,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The (vertex, triangle of another panel) pairs closer than their half-thicknesses:
    (pairs, gaps (m, negative), each vertex's panel); ``only`` as in :func:`_thin_places`."""
    pairs, gap, vert_panel = _face_gaps(vertices, triangles, tri_panels, thickness, only)
    close = gap < 0
    return pairs[close], gap[close], vert_panel


def _thin_places(
    design: Design,
    vertices: np.ndarray,
    triangles: np.ndarray,
    tri_panels: np.ndarray,
    thickness: Sequence[float],
    only: tuple[np.ndarray, np.ndarray] | None = None,
    fixed: np.ndarray | None = None,
) -> list[dict[str, Any]]:
    """Where the faces of two panels are closer than their half-thicknesses (mid-surface
    distance < (t_a + t_b)/2): per pair of panels, the deepest place, its gap (m, negative)
    and position, deepest first. ``only`` = (vertex mask, triangle mask) keeps the pairs of
    a selected vertex and a selected triangle."""
    x = np.asarray(vertices)
    tp = np.asarray(tri_panels)
    pairs, gap, vert_panel = _thin_pairs(vertices, triangles, tri_panels, thickness, only)
    found = [(int(vert_panel[p[0]]), int(tp[p[1]]), float(g), x[p[0]]) for p, g in zip(pairs, gap, strict=True)]
    if only is None:  # and the edges that come closer between their vertices
        quads, edge_gap, panels = _edge_face_gaps(vertices, triangles, tri_panels, thickness, fixed)
        close = edge_gap < 0
        found += [
            (int(a), int(b), float(g), x[q].mean(axis=0))
            for q, g, (a, b) in zip(quads[close], edge_gap[close], panels[close], strict=True)
        ]
    out: dict[tuple[int, int], dict[str, Any]] = {}
    for a, b, g, point in found:
        key = (min(a, b), max(a, b))
        if key not in out or g < out[key]["gap"]:
            out[key] = {
                "panels": [design.panels[key[0]].name, design.panels[key[1]].name],
                "gap": g,
                "point": np.asarray(point, dtype=float).tolist(),
            }
    return sorted(out.values(), key=lambda p: p["gap"])


def _describe_sites(design: Design, stage: StageResult, sites: list[dict[str, Any]], most: int = 4) -> str:
    """Crossing sites grouped by panel pair and place (within 1 m), largest groups first,
    each with its centre and the nearest overlap between those panels (index, order,
    distance from its Stage III position) or support, whichever is nearer."""
    groups: list[tuple[tuple[int, int], list[np.ndarray]]] = []
    for site in sites:
        a, b = (int(v) for v in site["panels"])
        key = (min(a, b), max(a, b))
        point = np.asarray(site["point"], dtype=float)
        for k, points in groups:
            if k == key and np.linalg.norm(points[0] - point) < 1.0:
                points.append(point)
                break
        else:
            groups.append((key, [point]))
    parts = []
    for (a, b), points in sorted(groups, key=lambda g: -len(g[1]))[:most]:
        centre = np.mean(points, axis=0)
        pa, pb = design.panels[a], design.panels[b]
        near, best = "", np.inf
        for j, ov in enumerate(stage.overlaps):
            if {ov["over"], ov["under"]} != {pa.name, pb.name}:
                continue
            ko = design.panel_index(ov["over"])
            at = ov.get("over_position", stage.panels[ko].vertices[ov["over_vertex"]])
            dist = float(np.linalg.norm(np.asarray(at, dtype=float) - centre))
            if dist < best:
                best, near = dist, f", {dist:.2f} m from overlaps[{j}] ({ov['over']} over {ov['under']})"
        for p in (pa, pb):
            for end, where in ((p.start, "start"), (p.end, "end")):
                dist = float(np.linalg.norm(np.asarray(end) - centre))
                if dist < best:
                    best, near = dist, f", {dist:.2f} m from the {where} support of {p.name}"
        parts.append(
            f"{len(points)} between {pa.name} and {pb.name} around "
            f"({centre[0]:.2f}, {centre[1]:.2f}, {centre[2]:.2f}){near}"
        )
    return "; ".join(parts)


def _check_supports_apart(
    design: Design, mesh: _core.ShellMesh, sim: _core.ShellSimulation, thickness: Sequence[float]
) -> None:
    """Raises DesignError where the clamped parts of two panels (a fixed vertex and a
    triangle with every vertex fixed, or two edges with all four vertices fixed) are closer
    than their half-thicknesses: no solve can move them, the barrier of the static solve is
    infinite there, and the run would otherwise end at its limits with the faces still too
    close (the braid 0.21 m apart on 7 rows). The edge pairs find clamped cross-sections
    that cut through each other between their vertices (two twisted panels 0.2 m apart,
    0.26 m wide, their ends turned ±30°: every vertex–triangle pair is clear)."""
    fixed = np.asarray(sim.fixed, dtype=bool)
    tris = np.asarray(mesh.triangles)
    keep = np.asarray(fixed[tris].all(axis=1), dtype=bool)
    if not fixed.any():
        return
    # Every triangle gives each vertex its panel; only fixed vertices against fixed
    # triangles count (a free vertex next to its own panel's clamp is not a support).
    # Each pair of supports (a panel's start or end) too close is named once, at its
    # deepest place (a symmetric design has them in pairs).
    x = np.asarray(mesh.vertices, dtype=float)
    tp = np.asarray(mesh.triangle_panels)
    pairs, gap, vertex_panel = _thin_pairs(x, tris, tp, thickness, only=(fixed, keep))
    ends = np.array([[q.start, q.end] for q in design.panels], dtype=float)  # (panels, 2, 3)

    def support(v: np.ndarray, panel: np.ndarray) -> np.ndarray:  # 2·panel + (0 start, 1 end)
        out: np.ndarray = 2 * panel + np.argmin(np.linalg.norm(v[:, None, :] - ends[panel], axis=2), axis=1)
        return out

    a = support(x[pairs[:, 0]], vertex_panel[pairs[:, 0]])
    b = support(x[tris[pairs[:, 1]]].mean(axis=1), tp[pairs[:, 1]])
    points = x[pairs[:, 0]]
    quads, edge_gap, panels = _edge_face_gaps(x, tris, tp, thickness)
    clamped = fixed[quads].all(axis=1) & (edge_gap < 0)
    if clamped.any():
        quads, panels = quads[clamped], panels[clamped]
        a = np.concatenate([a, support(x[quads[:, :2]].mean(axis=1), panels[:, 0])])
        b = np.concatenate([b, support(x[quads[:, 2:]].mean(axis=1), panels[:, 1])])
        gap = np.concatenate([gap, edge_gap[clamped]])
        points = np.concatenate([points, x[quads].mean(axis=1)])
    deepest: dict[tuple[int, int], int] = {}
    for j in np.argsort(gap, kind="stable"):
        deepest.setdefault((int(min(a[j], b[j])), int(max(a[j], b[j]))), int(j))

    def name(g: int) -> str:
        return f"{design.panels[g // 2].name}.{('start', 'end')[g % 2]}"

    parts = []
    # deepest first, ties (symmetric supports, equal to round-off) in the supports' order
    for (ga, gb), j in sorted(deepest.items(), key=lambda kv: (round(float(gap[kv[1]]), 6), kv[0])):
        point = points[j]
        deep = (
            "cut through each other"  # their mid-surfaces cross: the gap is the whole thickness
            if -gap[j] >= 0.5 * (thickness[ga // 2] + thickness[gb // 2]) - 1e-9
            else f"are {1e3 * -gap[j]:.2f} mm closer than their half-thicknesses"
        )
        parts.append(
            f"the clamped supports {name(ga)} and {name(gb)} {deep} at ({point[0]:.3f}, {point[1]:.3f}, {point[2]:.3f})"
        )
    if not parts:
        return
    raise DesignError(
        "panels",
        "; ".join(parts) + ": the shell stage cannot move fixed vertices; move the supports "
        "(start/end) further apart, or make the panels thinner or narrower or their end twists smaller",
    )


def _places(thin: list[dict[str, Any]]) -> str:
    return "; ".join(
        f"{p['panels'][0]}/{p['panels'][1]} ({1e3 * -p['gap']:.1f} mm too close at "
        f"({p['point'][0]:.2f}, {p['point'][1]:.2f}, {p['point'][2]:.2f}))"
        for p in thin[:3]
    )


def _energies(design: Design, stage: StageResult, sim: _core.ShellSimulation) -> dict[str, Any]:
    """The shell's energies (J) at its current positions and their ratios to the rod's:
    ``energy.{bend, membrane, gauss, contact, coupling, total}`` (membrane includes the
    optional edge-length and area terms; contact is the thickness-aware repulsion; coupling
    the overlap springs), ``rod_energy`` (Stage III's elastic energy: bend, twist and
    stretch, not the load's potential), ``rod_to_shell`` = rod_energy /
    (bend + membrane + gauss), and ``plate_reference`` = :func:`rod_plate_energy` with
    ``shell_to_plate_reference`` = (bend + membrane + gauss) / plate_reference."""
    e = sim.energy()
    sim.refresh_contact()
    x = np.asarray(sim.positions)
    coupling = float(sim.coupling_energy())
    g = np.array([0.0, 0.0, -9.81]) if design.gravity else np.zeros(3)
    gravity = -float(np.asarray(sim.physical_masses) @ (x @ g))
    contact = max(float(sim.potential()) - e["total"] - coupling - gravity, 0.0)
    elastic = e["bending"] + e["membrane"] + e["length"] + e["area"] + e["gauss"]
    # the rod's elastic energy: its total less the load's potential (gravity), as the
    # shell's elastic energy is compared with it (with gravity on, the trefoil's total is
    # 2818 J of which 2180 J is the load's: the ratio read 3.72 instead of 0.84)
    rod = float(stage.energy["total"]) - float(stage.energy.get("load", 0.0))
    reference = rod_plate_energy(design, stage)
    return {
        "energy": {
            "bend": float(e["bending"]),
            "membrane": float(e["membrane"] + e["length"] + e["area"]),
            "gauss": float(e["gauss"]),
            "contact": contact,
            "coupling": coupling,
            "total": elastic + contact + coupling,
        },
        "rod_energy": rod,
        "rod_to_shell": rod / elastic if elastic > 0 else None,
        "plate_reference": reference,
        "shell_to_plate_reference": elastic / reference if reference > 0 else None,
    }


def _overlap_sides(design: Design, stage: StageResult, mesh: _core.ShellMesh, x: np.ndarray) -> list[dict[str, Any]]:
    """Per Stage III overlap, at mesh positions ``x``: the coupled mesh points' distance
    (m), clearance (distance less the half-thicknesses), ``side`` (m: p_over − p_under
    along the over panel's normal there at ``x``, or vertical) and ``order_ok``.

    The normal is the over panel's own at ``x`` (its frame at the point,
    :func:`coupling_frame`, oriented as its Stage III m₂), as the rod's order
    p_over − p_under = d·m₂ is in the over panel's frame: a panel that turns at a
    connector keeps its order. Against the Stage III normal, a star of six chords at 50
    edges (tests/woven.py, with an overlap at two supports, now refused) was reported
    1.6 mm the wrong way round at a connector whose over panel had turned 92°, the under
    panel 60 mm on its under side."""
    thickness = np.array([p.thickness for p in design.panels])
    start = np.asarray(mesh.vertices, dtype=float)
    out = []
    for ov in stage.overlaps:
        ko, ku = design.panel_index(ov["over"]), design.panel_index(ov["under"])
        po = overlap_point(ov, "over", design.panels[ko].edges)
        a = coupled_point(mesh, ko, po)
        b = coupled_point(mesh, ku, overlap_point(ov, "under", design.panels[ku].edges))
        v = point_at(x, a) - point_at(x, b)
        if ov["kind"] == "vertical":
            side = float(v[2])
        else:
            m2 = coupling_normal(stage.panels[ko].m2, po)
            frame = coupling_frame(mesh, ko, a)
            side = float(v @ (_frame_normal(x, frame) * np.sign(_frame_normal(start, frame) @ m2)))
        dist = float(np.linalg.norm(v))
        out.append(
            {
                "over": ov["over"],
                "under": ov["under"],
                "distance": dist,
                "clearance": dist - 0.5 * (thickness[ko] + thickness[ku]),
                "side": side,
                "order_ok": bool(side > 0) if ov["kind"] != "proximity" else True,
            }
        )
    return out


def _frame_normal(x: np.ndarray, frame: tuple[int, int, int, int]) -> np.ndarray:
    """Unit normal of a coupling frame (P, Q, R, S) at positions ``x``: along × across."""
    p, q, r, s = frame
    n = np.cross(x[q] - x[p], x[s] - x[r])
    out: np.ndarray = n / max(float(np.linalg.norm(n)), 1e-300)
    return out


def _check_orders(
    design: Design, stage: StageResult, mesh: _core.ShellMesh, sim: _core.ShellSimulation, start: bool
) -> None:
    """Raises ShellNotConvergedError where an overlap's coupled mesh points are the wrong
    way round. At the start only a point next to a clamp, which the snap leaves where the
    mesh has it (:func:`snap_to_rod_points`), can be: the mesh's centreline rounds the
    rod's vertices, and on long rod edges it can pass the rod's coupled point by more than
    a small offset."""
    sides = _overlap_sides(design, stage, mesh, np.asarray(sim.positions, dtype=float))
    flipped = [(j, o) for j, o in enumerate(sides) if not o["order_ok"]]
    if not flipped:
        return
    edges = {p.name: p.length / p.edges for p in design.panels}
    places = "; ".join(
        f"overlaps[{j}] ({o['over']} over {o['under']}): {1e3 * -o['side']:.1f} mm on the wrong side"
        for j, o in flipped
    )
    when = "in the shell mesh of the Stage III shape" if start else "after the shell stage"
    longest = max(max(edges[o["over"]], edges[o["under"]]) for _, o in flipped)
    why = (
        f"The mesh follows the rod between its vertices ({longest:.2f} m apart on these panels) "
        "less closely than the offset"
        if start
        else "The relaxation pushed the under panel through the over panel's plane at these connectors"
    )
    raise ShellNotConvergedError(
        f"the coupled points of {len(flipped)} overlap(s) are the wrong way round {when}: {places}",
        _result(sim, mesh, 0.0, converged=False),
        hint=f"{why}: give these panels more edges, or the overlaps a larger offset.",
    )


def _supports(mesh: _core.ShellMesh) -> np.ndarray:
    """A mask of the mesh's clamped support vertices."""
    fixed = np.zeros(mesh.n_vertices, dtype=bool)
    fixed[np.asarray(mesh.supports, dtype=np.int64)] = True
    return fixed


def _stage_dict(
    design: Design,
    stage: StageResult,
    mesh: _core.ShellMesh,
    result: ShellResult,
    initial: int,
    ran: bool,
    sim: _core.ShellSimulation | None = None,
) -> dict[str, Any]:
    """stages.shell of result.json; without ``ran`` only the check of the Stage III meshes.
    With ``sim``, the energies at its current positions (see :func:`_energies`)."""
    thickness = np.array([p.thickness for p in design.panels])
    x = result.vertices
    overlaps = [{k: v for k, v in o.items() if k != "side"} for o in _overlap_sides(design, stage, mesh, x)]
    out = {
        "ran": ran,
        "initial_intersections": int(initial),
        "intersections": int(result.intersections),
        "steps": int(result.steps),
        "seconds": float(result.seconds),
        "min_clearance": min_clearance(x, result.triangles, result.triangle_panels, thickness, _supports(mesh)),
        "overlaps": overlaps,
    }
    if sim is not None:
        out.update(_energies(design, stage, sim))
    if ran:
        out["residual"] = float(result.residual)  # N, largest free-vertex force
        out["panels"] = [
            {"name": p.name, "vertices": c.tolist()}
            for p, c in zip(design.panels, result.centrelines, strict=True)
        ]
        out["mesh"] = {
            "vertices": x.tolist(),
            "triangles": result.triangles.tolist(),
            "triangle_panels": result.triangle_panels.tolist(),
        }
    return out
