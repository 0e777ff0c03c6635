"""The 1:1 DXF cut files, read back with ezdxf: the outline is the rest length, the holes
sit at the connectors' arc lengths on the centreline, of the design's diameter."""

from __future__ import annotations

import csv
import json
import math
import xml.etree.ElementTree as ET
from pathlib import Path

import ezdxf
import numpy as np
import pytest
from export_case import crossing, rods

import interlace
from interlace import fabrication
from interlace.design import from_dict
from interlace.errors import DesignError
from interlace.stages import coupling_normal, point_position

SVG = "{http://www.w3.org/2000/svg}"


@pytest.fixture(scope="module")
def out(tmp_path_factory) -> Path:
    d = tmp_path_factory.mktemp("fab")
    result = rods()
    result.save(d)
    fabrication.write_fabrication(result, d / "fabrication")
    return d


def test_dxf_layers_units_and_outline_is_the_rest_length(out):
    saved = json.loads((out / "result.json").read_text(encoding="utf-8"))
    for dp in saved["design"]["panels"]:
        doc = ezdxf.readfile(out / "fabrication" / f"{dp['name']}.dxf")
        assert doc.units == ezdxf.units.MM
        assert not doc.audit().has_errors  # a valid file without ezdxf's standard styles (setup)
        assert {"cut", "drill", "mark"} <= {layer.dxf.name for layer in doc.layers}
        msp = doc.modelspace()
        cuts = msp.query("*[layer=='cut']")
        assert len(cuts) == 1 and cuts[0].dxftype() == "LWPOLYLINE" and cuts[0].closed
        pts = np.array([p[:2] for p in cuts[0].get_points()])
        length, width = 1000 * dp["length"], 1000 * dp["width"]
        assert np.ptp(pts[:, 0]) == pytest.approx(length, abs=1e-6)
        assert np.ptp(pts[:, 1]) == pytest.approx(width, abs=1e-6)
        perimeter = np.linalg.norm(np.diff(np.vstack([pts, pts[:1]]), axis=0), axis=1).sum()
        assert perimeter == pytest.approx(2 * (length + width), abs=1e-6)
        texts = [t.dxf.text for t in msp.query("TEXT[layer=='mark']")]
        assert any(t.startswith(dp["name"]) for t in texts) and "grain" in texts
        # Clamp zones: one rod edge at each end.
        zones = [e for e in msp.query("LWPOLYLINE[layer=='mark']") if e.closed]
        starts = sorted(min(p[0] for p in z.get_points()) for z in zones)
        edge = length / dp["edges"]
        assert starts == pytest.approx([0.0, length - edge], abs=1e-6)


def test_dxf_holes_at_the_connectors_arc_lengths_on_the_centreline(out):
    saved = json.loads((out / "result.json").read_text(encoding="utf-8"))
    st = saved["stages"]["III"]
    for dp in saved["design"]["panels"]:
        msp = ezdxf.readfile(out / "fabrication" / f"{dp['name']}.dxf").modelspace()
        holes = sorted(
            (c.dxf.center.x, c.dxf.center.y, 2 * c.dxf.radius) for c in msp.query("CIRCLE[layer=='drill']")
        )
        expected = [
            # the coupled point (edge, s): arc length (edge + s) × edge length
            (1000 * sum(o[f"{role}_point"]) * dp["length"] / dp["edges"], 1000 * dp["width"] / 2, 12.0)
            for o in st["overlaps"]
            for role in ("over", "under")
            if o[role] == dp["name"]
        ]
        assert len(holes) == len(expected) == 1
        assert np.allclose(holes, sorted(expected), atol=1e-6)


def test_drill_tilt_is_the_connector_axis_against_the_panel_normal(out):
    saved = json.loads((out / "result.json").read_text(encoding="utf-8"))
    st = saved["stages"]["III"]
    names = [p["name"] for p in saved["design"]["panels"]]
    rows = list(
        csv.DictReader((out / "fabrication" / "cut_list.csv").read_text(encoding="utf-8").splitlines())
    )
    (o,) = st["overlaps"]
    over, under = (st["panels"][names.index(o[r])] for r in ("over", "under"))
    axis = np.subtract(o["over_position"], o["under_position"])
    axis /= np.linalg.norm(axis)
    for panel, role in ((over, "over"), (under, "under")):
        edge, s = o[f"{role}_point"]
        v = np.asarray(panel["vertices"])
        assert np.allclose(o[f"{role}_position"], point_position(v, (edge, s)), atol=1e-9)
        # the panel's normal at the coupled point, as the stacked coupling holds it
        normal = coupling_normal(np.asarray(panel["m2"]), (edge, s))
        expected = np.degrees(np.arccos(min(abs(axis @ normal), 1.0)))
        (row,) = [r for r in rows if r["role"] == role]
        assert float(row["drill_tilt_deg"]) == pytest.approx(expected, abs=0.006)
    # A stacked coupling runs along the normal m2 of the over panel's coupled edge: no tilt.
    assert float(next(r for r in rows if r["role"] == "over")["drill_tilt_deg"]) == pytest.approx(0.0, abs=0.01)
    under_tilt = float(next(r for r in rows if r["role"] == "under")["drill_tilt_deg"])
    assert under_tilt > 0.01  # the under panel's normal is another


def test_connector_diameter_from_the_design_reaches_dxf_svg_and_cut_list(tmp_path):
    d = crossing().to_dict()
    d["overlaps"][0]["connector_diameter"] = 0.02
    result = interlace.solve(from_dict(d), stages=("I", "II", "III"), shell="never")
    fabrication.write_fabrication(result, tmp_path, scale=20)
    radius = {c.dxf.radius for c in ezdxf.readfile(tmp_path / "A.dxf").modelspace().query("CIRCLE")}
    assert radius == {10.0}
    rows = list(csv.DictReader((tmp_path / "cut_list.csv").read_text(encoding="utf-8").splitlines()))
    assert {float(r["hole_diameter_m"]) for r in rows} == {0.02}
    # The SVG at 1:20: the outline is length/20 in sheet mm, the hole 1 mm across.
    root = ET.parse(tmp_path / "A.svg").getroot()
    outline = root.find(f".//{SVG}rect[@id='outline']")
    assert float(outline.get("width")) == pytest.approx(8000 / 20)
    hole = root.find(f".//{SVG}circle[@id='hole-0-over']")
    assert 2 * float(hole.get("r")) == pytest.approx(1.0)


def test_svg_is_one_to_one_by_default(out):
    root = ET.parse(out / "fabrication" / "A.svg").getroot()
    assert fabrication.SCALE == 1
    assert float(root.find(f".//{SVG}rect[@id='outline']").get("width")) == pytest.approx(8000.0)


@pytest.mark.parametrize(
    ("value", "message"),
    [
        (0, "overlaps[0].connector_diameter: 0 is not allowed: must be > 0"),
        (-0.01, "overlaps[0].connector_diameter: -0.01 is not allowed: must be > 0"),
        (0.5, "overlaps[0].connector_diameter: 0.5 is not allowed: must be ≤ 0.2"),
    ],
)
def test_bad_connector_diameter_is_refused_naming_the_field(value, message):
    d = crossing().to_dict()
    d["overlaps"][0]["connector_diameter"] = value
    with pytest.raises(DesignError) as e:
        from_dict(d)
    assert str(e.value).startswith(message)


def test_bad_scale_is_refused(tmp_path):
    for scale in (0.0, -1.0, math.inf):
        with pytest.raises(ValueError, match="scale"):
            fabrication.write_fabrication(rods(), tmp_path, scale=scale)
