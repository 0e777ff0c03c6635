"""``interlace serve``: the solve as a Grasshopper Hops endpoint (McNeel's ghhops-server).

Two components, each a URL that Hops' component is pointed at:

* ``/interlace`` — a design file's JSON text in (the ``Design`` input), plus ``Stages``
  (e.g. ``I,II,III``) and ``Shell`` (``auto``, ``always``, ``never``);
* ``/interlace_lines`` — panel lines in (each line is a panel's chord, start support →
  end support) with ``LengthRatio`` (panel length / span), ``Width``, ``Thickness``,
  ``Edges``, the end twists and the overlaps as JSON text (panels are named P1, P2, …).

Both answer with the final geometry: ``Centrelines`` (polyline curves), ``Meshes``
(mid-surfaces with utilisation colours), ``Energies`` (total J per rod stage run),
``Reactions`` (per panel the force on it at its start, then at its end, N),
``Utilisation`` (per panel, the governing max(bending, torsion), –) and ``Result`` (the
whole result.json as text). A bad design comes back as the Hops error naming the field.

The server is ghhops-server's own (the standard library's threading HTTP server), bound
to 127.0.0.1 unless told otherwise. ghhops-server imports its Flask middleware on import
and so needs werkzeug installed, though the default server does not use it.
"""

from __future__ import annotations

import json
import threading
import traceback
from http.server import ThreadingHTTPServer
from typing import Any

import ghhops_server as hs
import numpy as np
import rhino3dm as r3
from ghhops_server.middlewares.hopsdefault import HopsDefault, _HopsHTTPHandler

from .design import Design, from_dict
from .errors import DesignError, SolveError
from .export import panel_meshes, site_origin, utilisation_rgb
from .result import Result, dumps

DEFAULT_PORT = 5000


def _polyline(points: Any) -> r3.PolylineCurve:
    return r3.PolylineCurve([r3.Point3d(*map(float, p)) for p in points])


def _mesh(vertices: Any, faces: Any, colours: Any) -> r3.Mesh:
    m = r3.Mesh()
    # In double precision in site coordinates, where single precision loses the width.
    add = m.Vertices.AddPoint3d if site_origin([np.asarray(vertices)]).any() else m.Vertices.Add
    for p in vertices:
        add(*map(float, p))
    for a, b, c in faces:
        m.Faces.AddFace(int(a), int(b), int(c))
    for c in colours:
        m.VertexColors.Add(*(int(round(255 * x)) for x in c))
    m.Normals.ComputeNormals()
    m.Compact()
    return m


def outputs(result: Result) -> tuple[list[Any], list[Any], list[float], list[Any], list[float], str]:
    """What both components answer, from a Result (nothing re-solved)."""
    meshes = panel_meshes(result, "final")
    curves = [_polyline(m.centreline) for m in meshes]
    surfaces = [_mesh(m.vertices, m.faces, utilisation_rgb(m.utilisation)) for m in meshes]
    energies = [float(st.energy["total"]) for st in result.stages.values()]
    reactions = [
        r3.Vector3d(*map(float, r[end]["force"])) for r in result.final.reactions for end in ("start", "end")
    ]
    utilisation = [float(m.utilisation.max()) for m in meshes]
    return curves, surfaces, energies, reactions, utilisation, dumps(result.to_dict(), indent=None)


def _solve(design: Design, stages: str, shell: str) -> tuple[Any, ...]:
    from .pipeline import solve

    names = tuple(s.strip() for s in stages.split(",") if s.strip())
    return outputs(solve(design, stages=names, shell=shell))


OUTPUTS = [
    hs.HopsCurve("Centrelines", "C", "final centreline of each panel (m)", hs.HopsParamAccess.LIST),
    hs.HopsMesh(
        "Meshes", "M", "final mid-surface of each panel, coloured by utilisation", hs.HopsParamAccess.LIST
    ),
    hs.HopsNumber("Energies", "E", "total elastic energy of each rod stage run (J)", hs.HopsParamAccess.LIST),
    hs.HopsVector(
        "Reactions", "R", "per panel: support force at start, then at end (N)", hs.HopsParamAccess.LIST
    ),
    hs.HopsNumber(
        "Utilisation", "U", "per panel: max(bending, torsion) utilisation (-)", hs.HopsParamAccess.LIST
    ),
    hs.HopsString("Result", "J", "the whole result.json"),
]


class _Hops(HopsDefault):
    """ghhops-server's app, but a bad design or a failed stage comes back as its message
    alone: ghhops-server appends the handler's traceback to any exception's text, which
    Grasshopper then shows under the component."""

    def _process_solve_request(self, comp: Any, payload: Any) -> tuple[bool, str]:
        ok, inputs = self._prepare_inputs(comp, payload)
        if not ok:
            return False, str(self._return_with_err(f"Bad inputs: {inputs}"))
        try:
            returned = comp.handler(*inputs)
        except (DesignError, SolveError) as e:
            return False, str(self._return_with_err(str(e)))
        except Exception as e:  # a bug: the traceback, for its report
            text = f"internal error (a bug, please report it): {type(e).__name__}: {e}\n{traceback.format_exc()}"
            return False, str(self._return_with_err(text))
        ok, outputs = self._prepare_outputs(comp, returned)
        return ok, str(outputs if ok else self._return_with_err("Bad outputs"))


def build_hops() -> hs.base.HopsBase:
    """The Hops app with interlace's two components registered."""
    hs.Hops()  # sets up ghhops-server's rhino3dm conversions (for any app)
    hops = _Hops()

    @hops.component(
        "/interlace",
        name="interlace",
        nickname="interlace",
        description="Form-find a design (interlace's design JSON): rod stages, then the shell stage where panels cross",
        category="interlace",
        subcategory="form finding",
        inputs=[
            hs.HopsString("Design", "D", "the design file's JSON text"),
            hs.HopsString("Stages", "S", "stages to run, e.g. I,II,III"),
            hs.HopsString("Shell", "Sh", "shell stage: auto, always or never"),
        ],
        outputs=OUTPUTS,
    )
    def interlace(design: str, stages: str = "I,II,III", shell: str = "auto") -> tuple[Any, ...]:
        return _solve(_design(design), stages, shell)

    @hops.component(
        "/interlace_lines",
        name="interlace_lines",
        nickname="interlace lines",
        description="Form-find panels given as lines (chords from start to end support)",
        category="interlace",
        subcategory="form finding",
        inputs=[
            hs.HopsLine(
                "Lines", "L", "one line per panel: start support to end support (m)", hs.HopsParamAccess.LIST
            ),
            hs.HopsNumber("LengthRatio", "LR", "panel length / span (> 1)"),
            hs.HopsNumber("Width", "W", "panel width (m)"),
            hs.HopsNumber("Thickness", "T", "panel thickness (m)"),
            hs.HopsInteger("Edges", "N", "rod edges per panel"),
            hs.HopsNumber("TwistStart", "T0", "end twist at the start support (deg)"),
            hs.HopsNumber("TwistEnd", "T1", "end twist at the end support (deg)"),
            hs.HopsString("Overlaps", "O", 'overlaps as design JSON, e.g. [{"over": "P1", ...}]'),
            hs.HopsString("Shell", "Sh", "shell stage: auto, always or never"),
        ],
        outputs=OUTPUTS,
    )
    def interlace_lines(
        lines: list[Any],
        length_ratio: float = 1.2,
        width: float = 0.24,
        thickness: float = 0.015,
        edges: int = 40,
        twist_start: float = 0.0,
        twist_end: float = 0.0,
        overlaps: str = "[]",
        shell: str = "auto",
    ) -> tuple[Any, ...]:
        panels = []
        for k, line in enumerate(lines):
            a, b = line.From, line.To
            panels.append(
                {
                    "name": f"P{k + 1}",
                    "length": float(length_ratio) * a.DistanceTo(b),
                    "width": float(width),
                    "thickness": float(thickness),
                    "start": [a.X, a.Y, a.Z],
                    "end": [b.X, b.Y, b.Z],
                    "edges": int(edges),
                    "twist_deg": [float(twist_start), float(twist_end)],
                }
            )
        doc = {"panels": panels, "overlaps": _json(overlaps, "Overlaps")}
        return _solve(from_dict(doc), "I,II,III", shell)

    return hops


def _json(text: str, what: str) -> Any:
    try:
        return json.loads(text)
    except json.JSONDecodeError as e:
        raise DesignError(what, f"not valid JSON: {e.msg} at line {e.lineno} column {e.colno}") from None


def _design(text: str) -> Design:
    return from_dict(_json(text, "Design"))


def make_server(host: str = "127.0.0.1", port: int = DEFAULT_PORT) -> ThreadingHTTPServer:
    """A Hops HTTP server (not yet serving); ``port=0`` picks a free port."""
    handler = type("InterlaceHopsHandler", (_HopsHTTPHandler,), {"hops": build_hops()})
    return ThreadingHTTPServer((host, port), handler)


def serve_in_thread(host: str = "127.0.0.1", port: int = 0) -> tuple[ThreadingHTTPServer, threading.Thread]:
    """Starts a server in a daemon thread (for tests and notebooks); stop it with
    ``server.shutdown(); server.server_close()``."""
    server = make_server(host, port)
    thread = threading.Thread(target=server.serve_forever, name="interlace-hops", daemon=True)
    thread.start()
    return server, thread
