"""Rhino .3dm export (rhino3dm), one file per view (``I``, ``II``, ``III``, ``shell``,
``final``; see :mod:`interlace.export`).

Units are metres and z is up, as in ``result.json`` and as Rhino works. Each panel has
one layer, named as the panel, holding:

* ``<panel> centreline``: the centreline as a polyline curve (the solved vertices);
* ``<panel> mid-surface``: the mid-surface mesh with vertex normals and utilisation colours;
* ``<panel> solid``: a closed mesh, the mid-surface offset by ±t/2 along its normals;
* ``<panel> support start`` / ``<panel> support end``: points at the supports, with the
  support reactions of the rod stage as user strings (rod views);
* ``<panel> connector <j> <over|under>``: a point where overlap ``j`` couples the panel
  (at the coupled vertex's arc length along this view's centreline).

Every object and layer carries the user strings ``panel``, ``stage`` (the view) and
``utilisation`` (the panel's peak governing utilisation, –); the mid-surface also
``utilisation_warning`` where the shell moved the panel far (see
:func:`interlace.export.utilisation_warnings`).
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np
import rhino3dm as r3

from .export import (
    PanelMesh,
    connector_point,
    shell_meshes,
    site_origin,
    thicken,
    utilisation_rgb,
    utilisation_warnings,
)
from .fabrication import connectors
from .result import Result


def _points(xyz: np.ndarray) -> list[r3.Point3d]:
    return [r3.Point3d(x, y, z) for x, y, z in np.asarray(xyz, dtype=float).tolist()]


def _mesh(vertices: np.ndarray, faces: np.ndarray, normals: np.ndarray | None, rgb: np.ndarray | None) -> r3.Mesh:
    m = r3.Mesh()
    # Single-precision vertices: ``Vertices.Add`` keeps a double-precision copy whose
    # write costs ~40 µs a vertex (0.15 s for one shell panel's solid), and the file read
    # back held only the single-precision values anyway. So the copy is dropped once all
    # are added (what is left are the same float32 values as setting Point3f items, in a
    # quarter of the time: no Point3f made per vertex).
    # Far from the origin (site coordinates), single precision loses the panel's width
    # (0.5 m steps at a UTM northing of 5e6 m): there each vertex is added in double.
    vlist: Any = m.Vertices  # UseDoublePrecisionVertices is missing from rhino3dm's stubs
    double = len(vertices) > 0 and bool(site_origin([vertices]).any())
    add_vertex = vlist.AddPoint3d if double else vlist.Add
    for x, y, z in np.asarray(vertices, dtype=float).tolist():
        add_vertex(x, y, z)
    if not double:
        vlist.UseDoublePrecisionVertices = False
    add_face = m.Faces.AddFace
    for a, b, c in np.asarray(faces, dtype=np.int64).tolist():
        add_face(a, b, c)
    if normals is not None:
        add_normal = m.Normals.Add
        for x, y, z in np.asarray(normals, dtype=float).tolist():
            add_normal(x, y, z)
    else:
        m.Normals.ComputeNormals()
    if rgb is not None:
        add_colour = m.VertexColors.Add
        for r, g, b in np.round(rgb * 255).astype(int).tolist():
            add_colour(r, g, b)
    m.Compact()
    return m


def _attributes(layer: int, name: str, strings: dict[str, str]) -> r3.ObjectAttributes:
    a = r3.ObjectAttributes()
    a.LayerIndex = layer
    a.Name = name
    for k, v in strings.items():
        a.SetUserString(k, v)
    return a


class RhinoMeshes:
    """Each panel's mid-surface and solid as rhino3dm meshes, built once per
    :class:`PanelMesh` (the ``final`` view repeats another view's meshes)."""

    def __init__(self) -> None:
        self._built: dict[int, tuple[PanelMesh, r3.Mesh, r3.Mesh]] = {}

    def get(self, m: PanelMesh) -> tuple[r3.Mesh, r3.Mesh]:
        hit = self._built.get(id(m))
        if hit is None or hit[0] is not m:
            mid = _mesh(m.vertices, m.faces, m.normals, utilisation_rgb(m.utilisation))
            sv, sf = thicken(m.vertices, m.faces, m.normals, m.thickness)
            hit = (m, mid, _mesh(sv, sf, None, None))
            self._built[id(m)] = hit  # `m` is held, so its id is not reused
        return hit[1], hit[2]


def build_3dm(
    result: Result, view: str, meshes: list[PanelMesh], built: RhinoMeshes | None = None
) -> r3.File3dm:
    """The .3dm model of one view (see the module's docstring); ``built``: meshes
    already converted for another view."""
    built = built if built is not None else RhinoMeshes()
    f = r3.File3dm()
    f.Settings.ModelUnitSystem = r3.UnitSystem.Meters
    f.Settings.ModelAbsoluteTolerance = 1e-4
    warnings = utilisation_warnings(result, view)
    marks = connectors(result)
    # The shell stage reports no reactions; a rod stage's geometry carries its own.
    rod = view if view in result.stages else None if shell_meshes(result) else result.final.name
    reactions = result.stages[rod].reactions if rod else None
    for k, (m, panel) in enumerate(zip(meshes, result.design.panels, strict=True)):
        strings = {"panel": m.name, "stage": view, "utilisation": f"{float(m.utilisation.max()):.6g}"}
        layer = r3.Layer()
        layer.Name = m.name
        for key, v in strings.items():
            layer.SetUserString(key, v)
        li = f.Layers.Add(layer)
        f.Objects.AddCurve(
            r3.PolylineCurve(_points(m.centreline)), _attributes(li, f"{m.name} centreline", strings)
        )
        mid = dict(strings)
        if m.name in warnings:
            mid["utilisation_warning"] = warnings[m.name]
        mid_mesh, solid = built.get(m)
        f.Objects.AddMesh(mid_mesh, _attributes(li, f"{m.name} mid-surface", mid))
        f.Objects.AddMesh(solid, _attributes(li, f"{m.name} solid", strings))
        for end, point in (("start", m.centreline[0]), ("end", m.centreline[-1])):
            extra = dict(strings, end=end)
            if reactions is not None:
                extra["force_N"] = " ".join(f"{x:.6g}" for x in reactions[k][end]["force"])
                extra["moment_Nm"] = " ".join(f"{x:.6g}" for x in reactions[k][end]["moment"])
            f.Objects.AddPoint(
                r3.Point3d(*np.asarray(point, dtype=float).tolist()), _attributes(li, f"{m.name} support {end}", extra)
            )
        for c in marks[m.name]:
            p = connector_point(m.centreline, panel.edges, c.s / panel.length)
            extra = dict(strings, overlap=str(c.overlap), role=c.role, partner=c.partner, s_m=f"{c.s:.6g}")
            f.Objects.AddPoint(
                r3.Point3d(*np.asarray(p, dtype=float).tolist()), _attributes(li, f"{m.name} connector {c.overlap} {c.role}", extra)
            )
    return f


def write_3dm(
    result: Result, view: str, meshes: list[PanelMesh], path: Path, built: RhinoMeshes | None = None
) -> None:
    """Writes one view as a Rhino 7 .3dm file (opens in Rhino 7 and later)."""
    if not build_3dm(result, view, meshes, built).Write(str(path), 7):
        raise OSError(f"rhino3dm could not write {path}")
