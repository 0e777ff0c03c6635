"""Stage III no longer depends on where the vertices fall: the case studies at 0.5×,
0.75×, 1.5× and 2× their shipped edges solve (couplings anywhere on an edge, the
handle tolerance relative to the panel) and approach the finest one as the mesh is
refined. Rod stages only, no shell.

What is measured (energy relative to 2×, at 0.5 / 0.75 / 1 / 1.5×): trefoil 4.2 /
1.9 / 1.0 / 0.3 %, pentafoil 10.4 / 4.7 / 2.5 / 0.7 %, gridshell 14 / 9 / 6.6 /
2.1 %; apex within 0.25 % (trefoil), 0.25 % (pentafoil), 3 % (gridshell). The
energy's remaining gap is the per-edge material curvature's discretisation error
(issue 11, item 3), not the couplings: before, the trefoil at 30 edges landed on
another equilibrium (1408 J against ≈ 620 J).
"""

from __future__ import annotations

from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

import interlace
from interlace.design import validate
from interlace.stages import run_stages

EXAMPLES = Path(__file__).resolve().parents[1] / "examples"
FACTORS = (0.5, 0.75, 1.0, 1.5, 2.0)
APEX_TOL = {"trefoil": 0.005, "pentafoil": 0.005, "gridshell": 0.035}


def at(design: interlace.Design, f: float) -> interlace.Design:
    return validate(replace(design, panels=tuple(replace(p, edges=round(p.edges * f)) for p in design.panels)))


@pytest.mark.parametrize("name", ["trefoil", "pentafoil", "gridshell"])
def test_stage_three_approaches_one_equilibrium_as_edges_grow(name: str) -> None:
    base = interlace.load(EXAMPLES / f"{name}.json")
    energy, apex = [], []
    for f in FACTORS:
        _, st = run_stages(at(base, f))
        s = st["III"]
        assert s.max_constraint_violation < 1e-8
        energy.append(s.energy["total"])
        apex.append(max(p.vertices[:, 2].max() for p in s.panels))
    err = np.abs(np.asarray(energy[:-1]) - energy[-1]) / energy[-1]
    # one equilibrium: the gap to the finest closes (no jump to another branch) ...
    assert err[-1] < 0.025, err
    assert err[0] < 0.15, err
    assert err[-1] < 0.5 * err[0], err
    # ... and the shape agrees
    assert np.max(np.abs(np.asarray(apex) - apex[-1])) / apex[-1] < APEX_TOL[name], apex


def test_the_coupled_points_sit_on_the_centrelines_near_the_handles() -> None:
    d = interlace.load(EXAMPLES / "trefoil.json").with_edges(30)
    _, st = run_stages(d)
    for o, ov in zip(d.overlaps, st["III"].overlaps, strict=True):
        for role in ("over", "under"):
            edge, s = ov[f"{role}_point"]
            assert 0.0 <= s <= 1.0
            k = d.panel_index(getattr(o, role))
            v = st["III"].panels[k].vertices
            assert np.allclose(ov[f"{role}_position"], (1 - s) * v[edge] + s * v[edge + 1])
            assert ov[f"{role}_vertex"] == edge + (1 if s >= 0.5 else 0)
        # The shipped trefoil's handles fall between vertices at 30 edges.
        assert ov["distance"] == pytest.approx(o.offset, abs=1e-8)
    assert st["III"].energy["total"] < 700.0  # not the 1408 J branch of the vertex pairing


def test_handle_tolerance_is_relative_to_the_panel() -> None:
    d = interlace.load(EXAMPLES / "trefoil.json")
    tight = replace(d, handle_tolerance=1e-4)
    with pytest.raises(interlace.DesignError, match=r"handle_tolerance × length = 0.0001 ×"):
        run_stages(tight)
