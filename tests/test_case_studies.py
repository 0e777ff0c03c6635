"""The paper's case studies end to end, at the shipped resolution: physical sanity,
outputs, and no intersection left in the final geometry."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

import interlace
from interlace.output import write_outputs

EXAMPLES = Path(__file__).resolve().parent.parent / "examples"
CASES = [
    "trefoil",
    "pentafoil",
    "gridshell",
    "twisted-truss",
    "fig2-zero-twist",
    "fig2-single-end-twist",
    "fig2-symmetric-twist",
]


def solved(name: str, edges: int | None):
    d = interlace.load(EXAMPLES / f"{name}.json")
    if edges is not None:
        d = d.with_edges(edges)
    return d, interlace.solve(d)


@pytest.fixture(scope="module", params=CASES)
def case(request):
    return (request.param, *solved(request.param, None))


def check_physics(name, d, res):
    st = res.stages["III"]
    assert st.ipopt["status"] in (0, 1)
    assert st.max_constraint_violation < 1e-8
    for p, s in zip(d.panels, st.panels, strict=True):
        lengths = np.linalg.norm(np.diff(s.vertices, axis=0), axis=1)
        assert np.allclose(lengths, p.edge_length, atol=1e-8), p.name  # inextensible
        assert np.allclose(s.vertices[0], p.start, atol=1e-12) and np.allclose(
            s.vertices[-1], p.end, atol=1e-12
        )
        # clamped at the end vertices (second order): the free end edges turn with the
        # end curvature over half an edge, a few degrees from where Stage II put them
        s2 = res.stages["II"].panels[d.panel_index(p.name)]
        for a, b in ((0, 1), (-2, -1)):
            e3, e2 = s.vertices[b] - s.vertices[a], s2.vertices[b] - s2.vertices[a]
            assert e3 @ e2 > math.cos(math.radians(15.0)) * p.edge_length**2, p.name
    for ov in st.overlaps:
        assert ov["order_ok"], ov
        assert ov["distance"] == pytest.approx(ov["offset"], abs=1e-8)
    # no gravity in the paper's case studies: the supports' forces balance
    total = sum(np.add(r["start"]["force"], r["end"]["force"]) for r in st.reactions)
    scale = max(np.linalg.norm(r["start"]["force"]) for r in st.reactions)
    assert np.linalg.norm(total) < 1e-6 * scale
    apex = max(s.vertices[:, 2].max() for s in st.panels)
    if name == "trefoil":
        assert abs(apex - 4.8) < 0.3
    if name == "gridshell":
        assert apex <= 3.3


def test_case_study_physics(case):
    check_physics(*case)


def test_case_study_final_geometry_is_intersection_free(case):
    name, d, res = case
    sh = res.shell
    assert sh["intersections"] == 0
    assert sh["min_clearance"] > 0  # faces apart, not only mid-surfaces
    assert all(o["order_ok"] for o in sh["overlaps"])
    if name in ("trefoil", "pentafoil"):  # the paper needs the shell stage for these
        assert sh["ran"] and sh["initial_intersections"] > 0
    if sh["ran"]:  # and it ends in static equilibrium
        assert sh["at_rest"] and sh["residual"] <= sh["residual_tolerance"], sh["static"]
    assert res.warnings() == []  # balanced, and the shell near the rod's shape
    if name == "trefoil" and sh["ran"]:
        apex = max(np.asarray(p["vertices"])[:, 2].max() for p in sh["panels"])
        assert abs(apex - 4.8) < 0.3


def test_case_study_outputs(case, tmp_path):
    name, d, res = case
    out = write_outputs(res, tmp_path / name)
    for f in (
        "result.json",
        "report.md",
        "report.json",
        "meshes/III.glb",
        "figures/diagram.png",
        "fabrication/cut_list.csv",
    ):
        assert (out / f).is_file(), f
