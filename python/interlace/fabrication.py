"""Fabrication: per flat panel a 1:1 DXF cut file (:mod:`interlace.dxf`) and an SVG
cutting sheet (1:1 by default, ``scale`` for a print), and a cut list (CSV) with one
row per connector.

A panel is cut flat: a ``length × width`` rectangle of its thickness. Positions along
it are arc lengths from the start support; the rods are inextensible, so rod vertex
``i`` sits at ``s = i × edge_length`` in every stage. Across the width, a connector's
hole is on the centreline: Stage III couples centreline points (anywhere along an edge,
at ``s = (edge + t) × edge_length``), so the connector's axis (the line from the under
panel's coupled point to the over panel's) pierces each panel's mid-surface there. That axis need not be square to the panel: ``tilt`` is its
angle to the panel's normal m2 in Stage III (0° for the over panel of a ``stacked``
coupling, the angle between the two panels' normals for the under one), the angle to
drill at.
"""

from __future__ import annotations

import csv
import io
import math
import re
import xml.etree.ElementTree as ET
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from .design import Panel
from .result import Result, write_atomic
from .stages import coupling_normal, overlap_point, point_position

SCALE = 1  # drawings are 1:SCALE (default 1:1); SVG user units are millimetres on the sheet
HOLE_DIAMETER = 0.012  # m, a connector's hole where the overlap gives no connector_diameter
SVG_NS = "http://www.w3.org/2000/svg"
MARGIN = 15.0  # mm on the sheet
FONT = 3.5  # mm, ISO 3098 lettering
ROW = 5.5  # mm between lines of text


@dataclass(frozen=True)
class Connector:
    overlap: int  # index into design.overlaps
    role: str  # "over" or "under": this panel's side of the crossing
    partner: str
    s: float  # m from the start support
    tilt_deg: float = 0.0  # angle of the connector's axis to the panel normal (drill angle)
    diameter: float = HOLE_DIAMETER  # m, the hole


def connectors(result: Result) -> dict[str, list[Connector]]:
    """Per panel name, the stage III couplings on it, ordered along the panel."""
    design = result.design
    out: dict[str, list[Connector]] = {p.name: [] for p in design.panels}
    overlaps = result.stages["III"].overlaps if "III" in result.stages else []
    for j, o in enumerate(overlaps):
        d = design.overlaps[j].connector_diameter if j < len(design.overlaps) else None
        diameter = HOLE_DIAMETER if d is None else d
        for role, other in (("over", "under"), ("under", "over")):
            k, kp = design.panel_index(o[role]), design.panel_index(o[other])
            panel = design.panels[k]
            (e, t), pt = overlap_point(o, role, panel.edges), overlap_point(o, other, design.panels[kp].edges)
            state = result.stages["III"].panels[k]
            axis = point_position(result.stages["III"].panels[kp].vertices, pt) - point_position(state.vertices, (e, t))
            # The panel's normal at the connector, as the stacked coupling holds it.
            cos = abs(axis @ coupling_normal(state.m2, (e, t))) / max(float(np.linalg.norm(axis)), 1e-300)
            tilt = float(np.degrees(np.arccos(min(cos, 1.0))))
            out[panel.name].append(Connector(j, role, o[other], (e + t) * panel.edge_length, tilt, diameter))
    for items in out.values():
        items.sort(key=lambda c: c.s)
    return out


def sheet_names(result: Result) -> dict[str, str]:
    """Per panel name, a safe, unique file stem for its sheet (names may hold any character)."""
    out: dict[str, str] = {}
    for p in result.design.panels:
        stem = re.sub(r"[^\w.-]", "_", p.name).strip(".") or "panel"
        while stem.lower() in {v.lower() for v in out.values()}:  # case-insensitive file systems
            stem += "_"
        out[p.name] = stem
    return out


def _mm(x_m: float, scale: float) -> float:
    """A real length (m) as sheet millimetres."""
    return x_m * 1000.0 / scale


def _fmt(x: float) -> str:
    return f"{x:.3f}".rstrip("0").rstrip(".")


STYLE = f"""
text {{ font-family: sans-serif; font-size: {FONT}px; }}
.title {{ font-size: {1.4 * FONT:g}px; font-weight: bold; }}
.outline {{ fill: none; stroke: black; stroke-width: 0.35; }}
.clamp {{ fill: #dddddd; stroke: none; }}
.axis {{ stroke: #888888; stroke-width: 0.18; stroke-dasharray: 6 1.5 1 1.5; }}
.support {{ stroke: black; stroke-width: 0.5; }}
.connector {{ stroke: #c00000; stroke-width: 0.35; }}
.hole {{ fill: none; stroke: #c00000; stroke-width: 0.35; }}
text.connector {{ fill: #c00000; stroke: none; }}
.ruler {{ stroke: black; stroke-width: 0.25; }}
text.ruler {{ font-size: {0.8 * FONT:g}px; stroke: none; }}
"""


def _el(parent: ET.Element, tag: str, cls: str | None = None, text: str | None = None, **attrs: Any) -> ET.Element:
    """A child element; numbers are written in sheet mm to 0.001 mm."""
    a = {k.replace("_", "-"): (_fmt(v) if isinstance(v, float | int) else v) for k, v in attrs.items()}
    if cls:
        a["class"] = cls
    e = ET.SubElement(parent, tag, a)
    e.text = text
    return e


def panel_svg(panel: Panel, marks: list[Connector], clamped: bool, scale: float = SCALE) -> str:
    """The cutting sheet of one panel as SVG text (user unit = 1 mm of sheet)."""
    length, width = _mm(panel.length, scale), _mm(panel.width, scale)
    w_total = length + 2 * MARGIN
    x0, y0 = MARGIN, MARGIN + 3 * ROW + 2 * FONT  # the outline's top-left corner
    labels = [f"{c.role} {c.partner} (overlap {c.overlap}), s = {c.s:.3f} m" for c in marks]
    # Labels run up their tick (read from the right, as dimensions are), so close
    # connectors never overlap; the ruler goes below the longest (sans-serif width, roughly).
    label_top = y0 + width + 2.5
    ruler_y = label_top + max((0.5 * FONT * len(t) for t in labels), default=0.0) + ROW
    h_total = ruler_y + 2 * ROW + MARGIN
    svg = ET.Element(
        "svg",
        {
            "xmlns": SVG_NS,
            "width": f"{_fmt(w_total)}mm",
            "height": f"{_fmt(h_total)}mm",
            "viewBox": f"0 0 {_fmt(w_total)} {_fmt(h_total)}",
        },
    )
    _el(svg, "title", text=f"{panel.name}: cutting sheet")
    _el(
        svg,
        "desc",
        text=f"Flat panel {panel.name} at 1:{scale:g}: one user unit is 1 mm on the sheet, {scale:g} mm "
        "of timber. Positions s are arc lengths from the start support.",
    )
    _el(svg, "style", text=STYLE)
    _el(svg, "text", "title", f"{panel.name} — cut length {panel.length:.3f} m", x=MARGIN, y=MARGIN)
    note = "; grey: end edge held in the support clamp" if clamped else ""
    section = f"{panel.width:.3f} m × {panel.thickness:.3f} m section · scale 1:{scale:g} · sheet units mm"
    _el(svg, "text", None, section + note, x=MARGIN, y=MARGIN + ROW + 1)
    if clamped:  # Stages II and III clamp each end edge.
        edge = _mm(panel.edge_length, scale)
        for x in (x0, x0 + length - edge):
            _el(svg, "rect", "clamp", x=x, y=y0, width=edge, height=width)
    _el(svg, "rect", "outline", id="outline", x=x0, y=y0, width=length, height=width)
    _el(svg, "line", "axis", x1=x0, y1=y0 + width / 2, x2=x0 + length, y2=y0 + width / 2)
    for x, anchor, text in (
        (x0, "start", "start support s = 0 m"),
        (x0 + length, "end", f"end support s = {panel.length:.3f} m"),
    ):
        _el(svg, "line", "support", x1=x, y1=y0 - ROW, x2=x, y2=y0 + width + ROW / 2)
        _el(svg, "text", None, text, x=x, y=y0 - ROW - 1, text_anchor=anchor)
    for c, text in zip(marks, labels, strict=True):
        x = x0 + _mm(c.s, scale)
        tick = f"connector-{c.overlap}-{c.role}"
        _el(svg, "line", "connector", id=tick, x1=x, y1=y0 - 1.5, x2=x, y2=label_top - 1)
        hole_y = y0 + width / 2  # the hole, to scale, on the centreline
        _el(
            svg,
            "circle",
            "hole",
            id=f"hole-{c.overlap}-{c.role}",
            cx=x,
            cy=hole_y,
            r=_mm(c.diameter, scale) / 2,
        )
        # Turned −90° about its anchor, the text's baseline runs along the tick; a third
        # of the letter height to the right centres the letters on it.
        tx = x + FONT / 3
        turn = f"rotate(-90 {_fmt(tx)} {_fmt(label_top)})"
        _el(svg, "text", "connector", text, x=tx, y=label_top, text_anchor="end", transform=turn)
    # A metre ruler, to check a print's scale against.
    step = 1.0 if panel.length >= 3 else 0.5
    _el(svg, "line", "ruler", x1=x0, y1=ruler_y, x2=x0 + length, y2=ruler_y)
    for k in range(int(panel.length / step + 1e-9) + 1):
        x = x0 + _mm(k * step, scale)
        _el(svg, "line", "ruler", x1=x, y1=ruler_y, x2=x, y2=ruler_y + 2)
        _el(svg, "text", "ruler", f"{k * step:g} m", x=x, y=ruler_y + 2 + FONT, text_anchor="middle")
    ET.indent(svg)
    return ET.tostring(svg, encoding="unicode", xml_declaration=True) + "\n"


CUT_LIST_COLUMNS = [
    "panel",
    "dxf",
    "sheet",
    "length_m",
    "width_m",
    "thickness_m",
    "volume_m3",
    "mass_kg",
    "overlap",
    "role",
    "partner",
    "s_m",
    "drill_tilt_deg",
    "hole_diameter_m",
]


def cut_list(result: Result) -> str:
    """The cut list as CSV text: one row per connector (a panel without one has one row
    with the connector columns empty); the panel's columns repeat on each of its rows."""
    marks = connectors(result)
    sheets = sheet_names(result)
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    w.writerow(CUT_LIST_COLUMNS)
    for p in result.design.panels:
        volume = p.length * p.width * p.thickness
        head = [
            p.name,
            f"{sheets[p.name]}.dxf",
            f"{sheets[p.name]}.svg",
            repr(p.length),
            repr(p.width),
            repr(p.thickness),
            f"{volume:.6g}",
            f"{volume * p.material.rho:.4g}",
        ]
        rows = [
            [c.overlap, c.role, c.partner, f"{c.s:.6f}", f"{c.tilt_deg:.2f}", repr(c.diameter)]
            for c in marks[p.name]
        ]
        for row in rows or [[""] * 6]:
            w.writerow(head + row)
    return buf.getvalue()


def write_fabrication(result: Result, directory: Path, scale: float = SCALE) -> None:
    """Writes ``<panel>.dxf`` (1:1, mm) and ``<panel>.svg`` (1:``scale``) for every panel
    and ``cut_list.csv`` into ``directory``."""
    from .dxf import write_dxf

    if not (math.isfinite(scale) and scale > 0):
        raise ValueError(f"scale {scale!r} must be a finite number > 0 (the drawing is 1:scale)")
    directory = Path(directory)
    directory.mkdir(parents=True, exist_ok=True)
    marks = connectors(result)
    sheets = sheet_names(result)
    clamped = any(s in result.stages for s in ("II", "III"))
    for p in result.design.panels:
        write_atomic(directory / f"{sheets[p.name]}.svg", panel_svg(p, marks[p.name], clamped, scale))
        write_dxf(p, marks[p.name], clamped, directory / f"{sheets[p.name]}.dxf")
    write_atomic(directory / "cut_list.csv", cut_list(result))
