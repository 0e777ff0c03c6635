"""1:1 DXF cut files of the flat panels (ezdxf), one per panel.

Units are millimetres (``$INSUNITS`` = 4), drawn at full size. The panel lies with its
start support at x = 0 and its length along +x (the grain direction), its width along
+y from 0 to w, the centreline at y = w/2 and the width direction m1 pointing to +y.
Three layers, as a CAM program sorts its operations:

* ``cut`` — the outline: one closed polyline, ``length × width``;
* ``drill`` — one circle per connector, centred at its arc length along x on the
  centreline (y = w/2), of its hole diameter (see :mod:`interlace.fabrication`; the
  drill angle is written beside it on ``mark`` and in the cut list);
* ``mark`` — not cut: the clamp zones at the ends (one rod edge long, where the rod
  stages clamp the panel), the panel's name, the grain direction arrow and a label
  at each hole.
"""

from __future__ import annotations

from pathlib import Path

import ezdxf
from ezdxf import units

from .design import Panel
from .fabrication import Connector

LAYERS = {"cut": 1, "drill": 5, "mark": 3}  # ACI colours: red, blue, green
TEXT = 20.0  # mm, lettering on the mark layer


def panel_dxf(panel: Panel, marks: list[Connector], clamped: bool) -> ezdxf.document.Drawing:
    """The cut file of one panel (see the module's docstring)."""
    # No setup=True: its standard linetypes, text styles and dimension styles (none used
    # here; the TEXT entities use "Standard") were ~60 % of writing a file.
    doc = ezdxf.new("R2010")  # type: ignore[attr-defined]  # ezdxf re-exports new() implicitly
    doc.units = units.MM
    doc.header["$MEASUREMENT"] = 1  # metric
    for name, colour in LAYERS.items():
        doc.layers.add(name, color=colour)
    msp = doc.modelspace()
    length, width = 1000.0 * panel.length, 1000.0 * panel.width
    msp.add_lwpolyline(
        [(0, 0), (length, 0), (length, width), (0, width)], close=True, dxfattribs={"layer": "cut"}
    )
    for c in marks:
        x, y = 1000.0 * c.s, width / 2
        msp.add_circle((x, y), 500.0 * c.diameter, dxfattribs={"layer": "drill"})
        label = f"{c.role} {c.partner} ({c.overlap}) s={c.s:.3f} tilt {c.tilt_deg:.1f} deg"
        msp.add_text(label, height=0.5 * TEXT, dxfattribs={"layer": "mark"}).set_placement(
            (x + 500.0 * c.diameter + 2.0, y + 2.0)
        )
    if clamped:
        edge = 1000.0 * panel.edge_length
        for x in (0.0, length - edge):
            msp.add_lwpolyline(
                [(x, 0), (x + edge, 0), (x + edge, width), (x, width)],
                close=True,
                dxfattribs={"layer": "mark"},
            )
    msp.add_text(
        f"{panel.name}  L={panel.length:.3f} m  {panel.width:.3f} x {panel.thickness:.3f} m",
        height=TEXT,
        dxfattribs={"layer": "mark"},
    ).set_placement((0.0, width + 0.5 * TEXT))
    # The grain runs along the panel: an arrow on the centreline's first tenth.
    y, x1 = width / 4, min(0.1 * length, 1000.0)
    msp.add_line((0.05 * x1, y), (x1, y), dxfattribs={"layer": "mark"})
    msp.add_lwpolyline([(x1 - 30.0, y + 10.0), (x1, y), (x1 - 30.0, y - 10.0)], dxfattribs={"layer": "mark"})
    msp.add_text("grain", height=0.5 * TEXT, dxfattribs={"layer": "mark"}).set_placement((0.05 * x1, y + 5.0))
    return doc


def write_dxf(panel: Panel, marks: list[Connector], clamped: bool, path: Path) -> None:
    panel_dxf(panel, marks, clamped).saveas(path)
