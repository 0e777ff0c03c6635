"""The geometry every exporter shares, read from a :class:`Result` only (nothing re-solved).

One module per file format sits beside this one: :mod:`.gltf` (GLB), :mod:`.ply`,
:mod:`.rhino` (.3dm) and :mod:`.dxf` (flat cut files). Here live the panel meshes of
each stage, their vertex normals, a closed thick version (±t/2 along the normal) and
the utilisation carried by every mesh vertex.

A *view* is one stage's geometry: ``"I"``, ``"II"``, ``"III"`` (the rod stages'
two-row strips), ``"shell"`` (the shell stage's own meshes, where it ran) and
``"final"`` (the shell's where it ran, else the last rod stage's).

Utilisation on the shell's geometry: the shell stage reports no stresses, so its
meshes carry the last rod stage's utilisation, mapped by arc length along each panel.
Where the shell moved a panel's centreline by more than :data:`SHELL_MOVE_LIMIT` from
the rod stage, :func:`utilisation_warnings` says so (the figures, the GLB's extras and
the .3dm's user strings carry that sentence).
"""

from __future__ import annotations

import json
from collections.abc import Callable
from dataclasses import dataclass
from functools import partial
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from .report import bending_utilisation, shell_displacements, torsion_utilisation
from .result import Result
from .stages import point_position

if TYPE_CHECKING:
    from matplotlib.colors import TwoSlopeNorm

# m: beyond this the rod stage's stresses no longer describe the shell's shape well
# enough to act on without a look (5 cm, a fifth of a typical 0.24 m panel width).
SHELL_MOVE_LIMIT = 0.05

Mesh = tuple[str, np.ndarray, np.ndarray]  # (panel name, vertices (V, 3), triangles (F, 3))


@dataclass(frozen=True)
class PanelMesh:
    """One panel's mid-surface in one view."""

    name: str
    vertices: np.ndarray  # (V, 3) m
    faces: np.ndarray  # (F, 3) vertex indices, one orientation for the whole panel
    normals: np.ndarray  # (V, 3) unit, area-weighted vertex normals
    centreline: np.ndarray  # (N, 3) m
    utilisation: np.ndarray  # (V,) governing utilisation max(bending, torsion) at each vertex (–)
    thickness: float  # m


def panel_surface(vertices: np.ndarray, m1: np.ndarray, width: float) -> tuple[np.ndarray, np.ndarray]:
    """A two-row strip mesh of a panel's mid-surface from its centreline and width direction."""
    n = len(vertices) - 1
    # m1 lives on edges; average to vertices (ends take their edge's).
    mv = np.empty_like(vertices)
    mv[0], mv[-1] = m1[0], m1[-1]
    mv[1:-1] = m1[:-1] + m1[1:]
    mv /= np.linalg.norm(mv, axis=1, keepdims=True)
    pts = np.concatenate([vertices - 0.5 * width * mv, vertices + 0.5 * width * mv])
    faces = []
    for i in range(n):
        a, b, c, d = i, i + 1, n + 1 + i, n + 2 + i
        faces += [(a, b, d), (a, d, c)]
    return pts, np.asarray(faces, dtype=np.int64)


def stage_meshes(result: Result, stage: str) -> list[Mesh]:
    """(name, vertices, faces) per panel for a rod stage."""
    st = result.stages[stage]
    out = []
    for panel, state in zip(result.design.panels, st.panels, strict=True):
        v, f = panel_surface(state.vertices, state.m1, panel.width)
        out.append((panel.name, v, f))
    return out


def shell_meshes(result: Result) -> list[Mesh] | None:
    """(name, vertices, faces) per panel of the shell stage's mesh, or None if it did not run."""
    shell = result.shell
    if shell is None or shell.vertices is None or shell.triangles is None or shell.triangle_panels is None:
        return None
    v, f, tp = shell.vertices, shell.triangles, shell.triangle_panels
    out = []
    for k, panel in enumerate(result.design.panels):
        faces = f[tp == k]
        used = np.unique(faces)
        remap = np.full(len(v), -1, dtype=np.int64)
        remap[used] = np.arange(len(used))
        out.append((panel.name, v[used], remap[faces]))
    return out


def final_meshes(result: Result) -> list[Mesh]:
    """The final geometry: the shell stage's meshes when it ran, else the last rod stage's."""
    return shell_meshes(result) or stage_meshes(result, result.final.name)


# m: site origins are whole multiples of this (see site_origin).
SITE_GRID = 1000.0


def site_origin(points: list[np.ndarray]) -> np.ndarray:
    """Whole kilometres nearest the centre of the box around all ``points`` ((n, 3)
    arrays, m): zero for any design within 500 m of its coordinates' origin.

    Single precision, which GLB, PLY and Rhino's mesh vertices hold by default, resolves
    0.5 m at a UTM northing of 5·10⁶ m: there a panel's width and thickness vanish from
    the meshes. Where this origin is not zero, the GLB holds its vertices relative to it
    (the panel nodes translated back by it), the PLY and the .3dm in double precision."""
    stacked = np.concatenate([np.asarray(p, dtype=float).reshape(-1, 3) for p in points])
    centre = 0.5 * (stacked.min(axis=0) + stacked.max(axis=0))
    out: np.ndarray = np.round(centre / SITE_GRID) * SITE_GRID + 0.0  # + 0.0: no -0.0
    return out


def vertex_normals(vertices: np.ndarray, faces: np.ndarray) -> np.ndarray:
    """Area-weighted unit vertex normals, oriented as the faces are."""
    tri = vertices[faces]
    fn = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])  # length = 2 × area
    n = np.zeros_like(vertices)
    for c in range(3):
        np.add.at(n, faces[:, c], fn)
    out: np.ndarray = n / np.maximum(np.linalg.norm(n, axis=1, keepdims=True), 1e-300)
    return out


def thicken(
    vertices: np.ndarray, faces: np.ndarray, normals: np.ndarray, thickness: float
) -> tuple[np.ndarray, np.ndarray]:
    """A closed, outward-oriented solid: the mid-surface offset by ±t/2 along its vertex
    normals, with a wall along every boundary edge."""
    nv = len(vertices)
    top = vertices + 0.5 * thickness * normals
    bottom = vertices - 0.5 * thickness * normals
    # Boundary edges are used by one face; keep each in its face's direction.
    directed = np.concatenate([faces[:, [0, 1]], faces[:, [1, 2]], faces[:, [2, 0]]])
    key = np.sort(directed, axis=1)
    _, inverse, counts = np.unique(key, axis=0, return_inverse=True, return_counts=True)
    boundary = directed[counts[inverse.ravel()] == 1]
    a, b = boundary[:, 0], boundary[:, 1]
    walls = np.concatenate([np.stack([a, a + nv, b], axis=1), np.stack([b, a + nv, b + nv], axis=1)])
    tris = np.concatenate([faces, faces[:, ::-1] + nv, walls])
    return np.concatenate([top, bottom]), tris


def arc_fractions(line: np.ndarray) -> np.ndarray:
    """Arc length from the first vertex, as a fraction of the whole, per vertex."""
    s = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(line, axis=0), axis=1))])
    out: np.ndarray = s / s[-1]
    return out


def point_at_fraction(line: np.ndarray, t: float) -> np.ndarray:
    """The point at arc-length fraction ``t`` ∈ [0, 1] along a polyline."""
    s = arc_fractions(line)
    return np.array([np.interp(t, s, line[:, i]) for i in range(3)])


def connector_point(line: np.ndarray, edges: int, fraction: float) -> np.ndarray:
    """A connector at arc-length ``fraction`` of a centreline: on a rod's own polyline
    (``edges`` + 1 vertices) the coupled point as the rod holds it (the cubic through
    the four vertices around it, ``stages.point_position``), on a shell mesh's
    centreline the point of the polyline."""
    if len(line) != edges + 1:
        return point_at_fraction(line, fraction)
    sigma = min(max(fraction, 0.0), 1.0) * edges
    edge = min(int(sigma), edges - 1)
    return point_position(line, (edge, sigma - edge))


def rod_utilisation(result: Result, stage: str) -> list[np.ndarray]:
    """Per panel, the governing utilisation max(bending, torsion) at every centreline vertex
    of a rod stage (the ends, which carry no curvature, take their neighbour's)."""
    out = []
    for panel, state in zip(result.design.panels, result.stages[stage].panels, strict=True):
        u = np.maximum(bending_utilisation(state, panel), torsion_utilisation(state, panel))
        out.append(np.concatenate([u[:1], u, u[-1:]]))
    return out


def nearest_vertex(points: np.ndarray, line: np.ndarray) -> np.ndarray:
    """Per point, the index of the nearest vertex of ``line`` (squared distances summed
    over x, y, z as a k-d tree does; brute force in blocks of ~1M pairs: a panel has at
    most a few thousand of each, and scipy.spatial costs 0.2–0.4 s to import)."""
    points, line = np.asarray(points, dtype=float), np.asarray(line, dtype=float)
    out = np.empty(len(points), dtype=np.int64)
    step = max(1, 1_000_000 // max(len(line), 1))
    for i in range(0, len(points), step):
        p = points[i : i + step]
        # x² + y² + z² summed per coordinate, in that order (the sum over an (n, m, 3)
        # array's last axis gives the same numbers, ~6x slower).
        d = p[:, 0, None] - line[None, :, 0]
        square = d * d
        for k in (1, 2):
            np.subtract(p[:, k, None], line[None, :, k], out=d)
            square += d * d
        out[i : i + step] = np.argmin(square, axis=1)
    return out


def _on_mesh(vertices: np.ndarray, centreline: np.ndarray, u: np.ndarray) -> np.ndarray:
    """Utilisation at mesh vertices: each takes the value at the arc-length fraction of the
    nearest point of its own centreline, so it stays right where the mesh has moved."""
    near = nearest_vertex(vertices, centreline)
    t = arc_fractions(centreline)[near]
    return np.asarray(np.interp(t, np.linspace(0.0, 1.0, len(u)), u))


def views(result: Result) -> list[str]:
    """The views a result has: the rod stages run, ``shell`` where it ran, and ``final``."""
    return [*result.stages, *(["shell"] if shell_meshes(result) else []), "final"]


def view_stage(result: Result, view: str) -> str:
    """The rod stage whose stresses a view carries."""
    if view in result.stages:
        return view
    return result.final.name


def panel_meshes(result: Result, view: str) -> list[PanelMesh]:
    """Every panel's mesh, normals and utilisation in one view (see :func:`views`)."""
    if view in result.stages:
        meshes = stage_meshes(result, view)
        lines = [p.vertices for p in result.stages[view].panels]
    elif view in ("shell", "final"):
        shell = shell_meshes(result)
        if view == "shell" and shell is None:
            raise KeyError("the shell stage did not run: no 'shell' view")
        meshes = shell or stage_meshes(result, result.final.name)
        lines = result.final_vertices()
    else:
        raise KeyError(f"no view {view!r}; this result has {views(result)}")
    us = rod_utilisation(result, view_stage(result, view))
    out = []
    for (name, v, f), line, u, panel in zip(meshes, lines, us, result.design.panels, strict=True):
        out.append(
            PanelMesh(
                name, v, f, vertex_normals(v, f), np.asarray(line), _on_mesh(v, line, u), panel.thickness
            )
        )
    return out


def utilisation_warnings(result: Result, view: str = "final") -> dict[str, str]:
    """Per panel name, a warning where a view's geometry is the shell's and the shell moved
    the panel by more than :data:`SHELL_MOVE_LIMIT` from the rod stage whose stresses it carries."""
    if view in result.stages:
        return {}
    moved = shell_displacements(result)
    if moved is None:
        return {}
    stage = result.final.name
    return {
        p.name: (
            f"the shell stage moved {p.name} by up to {d:.3f} m (more than {SHELL_MOVE_LIMIT} m) from "
            f"stage {stage}; its utilisation is stage {stage}'s and may not hold for this shape"
        )
        for p, d in zip(result.design.panels, moved, strict=True)
        if d > SHELL_MOVE_LIMIT
    }


def view_meshes(result: Result) -> dict[str, list[PanelMesh]]:
    """Every view's meshes (see :func:`views`). ``final`` repeats the shell view where the
    shell stage ran, else the last rod stage's: it is given the same objects, not a copy."""
    out: dict[str, list[PanelMesh]] = {}
    for view in views(result):
        if view == "final":
            out[view] = out["shell" if "shell" in out else result.final.name]
        else:
            out[view] = panel_meshes(result, view)
    return out


def write_meshes(result: Result, directory: Path, meshes: dict[str, list[PanelMesh]] | None = None) -> None:
    """Per view: ``<view>.glb`` (upright, lit, one node per panel), ``<view>.3dm`` (Rhino)
    and ``<view>.ply``; per rod stage and shell, the centrelines as ``<view>_centrelines.json``.
    ``meshes``: :func:`view_meshes`, if already built."""
    for job in mesh_jobs(result, directory, meshes):
        job()


def mesh_jobs(
    result: Result, directory: Path, meshes: dict[str, list[PanelMesh]] | None = None
) -> list[Callable[[], None]]:
    """:func:`write_meshes` as independent jobs, one per set of meshes: the views that
    share one (``final`` and the view it repeats) are written by one job, which converts
    them for Rhino and PLY once. The largest first (faces times views: where two
    processes share the jobs, the small ones even out their ends)."""
    by_view = meshes if meshes is not None else view_meshes(result)
    groups: dict[int, list[str]] = {}
    for view, panels in by_view.items():
        groups.setdefault(id(panels), []).append(view)
    size = {id(names): len(names) * sum(len(m.faces) for m in by_view[names[0]]) for names in groups.values()}
    ordered = sorted(groups.values(), key=lambda names: -size[id(names)])  # stable: in view order where equal
    return [partial(_write_views, result, directory, names, by_view[names[0]]) for names in ordered]


def _write_views(result: Result, directory: Path, names: list[str], panels: list[PanelMesh]) -> None:
    """The mesh files of the views ``names``, which all show ``panels``."""
    from .gltf import write_glb
    from .ply import ply_bytes
    from .rhino import RhinoMeshes, write_3dm

    directory.mkdir(parents=True, exist_ok=True)
    rhino = RhinoMeshes()  # a view repeated as `final` is converted once
    ply = ply_bytes(panels)
    for view in names:
        write_glb(result, view, panels, directory / f"{view}.glb")
        (directory / f"{view}.ply").write_bytes(ply)
        write_3dm(result, view, panels, directory / f"{view}.3dm", rhino)
        if view != "final":
            lines = {m.name: m.centreline.tolist() for m in panels}
            (directory / f"{view}_centrelines.json").write_text(json.dumps(lines))


# The utilisation colour scale of every export and figure: diverging at 1.0, the limit,
# blue below (0 = dark blue), near-white at 1, red above, saturated at UTILISATION_VMAX.
UTILISATION_CMAP = "coolwarm"
UTILISATION_VMAX = 2.0


def utilisation_norm(top: float = UTILISATION_VMAX) -> TwoSlopeNorm:
    """0 → 1 → max(top, UTILISATION_VMAX): 1.0 is the middle of the scale whatever the peak."""
    from matplotlib.colors import TwoSlopeNorm

    return TwoSlopeNorm(vmin=0.0, vcenter=1.0, vmax=max(float(top), UTILISATION_VMAX))


def utilisation_rgb(u: np.ndarray) -> np.ndarray:
    """sRGB colours (N, 3) in [0, 1] on the fixed scale 0 → 1 → UTILISATION_VMAX (clipped)."""
    if not _SCALE:  # the colour map (a copy from the registry) and norm, made once: ~0.5 ms a call
        from matplotlib import colormaps

        _SCALE.extend([colormaps[UTILISATION_CMAP], utilisation_norm()])
    cmap, norm = _SCALE
    return np.asarray(cmap(norm(np.clip(u, 0.0, UTILISATION_VMAX))))[:, :3]


_SCALE: list[Any] = []  # utilisation_rgb's colour map and norm, neither changed after
