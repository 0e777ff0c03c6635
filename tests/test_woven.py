"""Woven designs that were not shipped, built in code (tests/woven.py): each ends
intersection-free by the exhaustive check, at rest, with the faces apart and every
overlap's order kept."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest
from woven import basket_weave, braided_strips

import interlace
from interlace import shell as S
from interlace.stages import run_stages


def check_woven(d, res):
    st3 = res.stages["III"]
    assert all(o["order_ok"] for o in st3.overlaps)
    sh = res.shell
    assert sh["ran"] and sh["initial_intersections"] > 0  # the weave needs the shell stage
    assert sh["intersections"] == 0
    # the exhaustive exact check over all triangle pairs of the final meshes
    m = sh["mesh"]
    tris = np.asarray(m["triangles"])
    tp = np.asarray(m["triangle_panels"])
    x = np.asarray(m["vertices"])
    panels = []
    for k in range(len(d.panels)):
        t = tris[tp == k]
        ids = np.unique(t)
        panels.append(S.MeshPanel(x[ids], np.searchsorted(ids, t)))
    assert S.simulation(S.build_mesh(panels), fix_supports=False).intersection_count() == 0
    assert sh["at_rest"] and sh["residual"] <= sh["residual_tolerance"]
    assert sh["min_clearance"] > 0  # faces apart, not only mid-surfaces
    assert all(o["order_ok"] for o in sh["overlaps"])


def test_basket_weave_with_alternating_order():
    d = basket_weave()
    assert len(d.overlaps) == 9
    overs = {(o.over[0], o.under[0]) for o in d.overlaps}
    assert overs == {("X", "Y"), ("Y", "X")}  # alternating
    check_woven(d, interlace.solve(d))


def test_two_strips_braided_with_three_inversions_get_an_answer_in_bounded_time():
    """Braided 0.1 m apart, the strips' widths overlap at their clamped supports, where no
    push can part them: the resolution phase stops once the crossing count stalls, well
    inside its budget, and names the supports. (Set 0.22 m apart they end at rest: the
    next test.)"""
    d = braided_strips(spacing=0.1)
    assert [(o.over, o.under) for o in d.overlaps] == [("A", "B"), ("B", "A"), ("A", "B")]
    with pytest.raises(interlace.SolveError) as err:
        interlace.solve(d)
    msg = str(err.value)
    assert "crossing triangle pairs remain" in msg and "no fewer for the last" in msg, msg
    assert "start support of" in msg or "end support of" in msg, msg
    steps = err.value.last_iterate["steps"]
    _, rs = run_stages(d)
    assert steps < S.step_budget(S.build_mesh(S.rod_panels(d, rs["III"])))


@pytest.mark.slow
def test_two_strips_braided_0_22_m_apart_end_at_rest():
    """0.22 m apart the resolution phase clears all 188 crossing pairs, leaving a coupling
    stretched 1.8 mm (2.5e8 N) and faces overlapping; the Newton static solve with the
    log-barrier contact brings it to rest from there (IPOPT's restoration phase did not:
    docs/shell-calibration.md, "Woven designs"). On 7 rows: on 5 the static solve is on a
    knife edge at this spacing (0.21 and 0.23 m failed on 5 rows with either mesher)."""
    d = braided_strips(spacing=0.22)
    d = replace(d, shell=replace(d.shell, rows=7))
    res = interlace.solve(d)
    check_woven(d, res)
    assert res.shell["static"]["method"] == "newton"


@pytest.mark.parametrize("build", [basket_weave, braided_strips])
def test_woven_designs_cross_in_stage_three(build):
    """Without the shell stage these designs are not done: their Stage III meshes cross."""
    d = build()
    _, rs = run_stages(d)
    mesh = S.build_mesh(S.rod_panels(d, rs["III"]))
    assert S.simulation(mesh).intersection_count() > 0
