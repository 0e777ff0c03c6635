"""Stage III no longer depends on where the vertices fall: the case studies at 0.5×,
0.75×, 1.5× and 2× their shipped edges solve (couplings anywhere on an edge, the
handle tolerance relative to the panel) and approach the finest one as the mesh is
refined. Rod stages only, no shell.

Measured (`python tests/test_rod_resolution.py`; energy relative to 2× the shipped
edges, at 0.5 / 0.75 / 1 / 1.5×; apex = highest point), with the bending in one
material frame per vertex, the second-order clamps and second-order couplings (each
point found as the handle's foot on the centreline, placed on the cubic through the
four vertices around it, the stacked normal blended between the two edges bracketing
it): trefoil 0.35 / 0.14 / 0.07 / 0.02 %, apex within 0.14 %; pentafoil 0.51 / 0.20 /
0.10 / 0.02 %, apex within 0.26 %; gridshell 1.66 / 0.09 / 0.10 / 0.10 %, apex −1.17 /
−0.07 / −0.14 / +0.01 %. The gridshell at 0.5× (25 edges, vertices turning by up to
1 rad) is outside the asymptotic range; from 0.75× on it is within 0.14 % in both.
The issue's targets (ISSUE_TARGET_ENERGY / ISSUE_TARGET_APEX at every resolution)
hold but for the gridshell's apex at 0.5×. Before the second-order couplings (closest
point of the polyline, chord, the over edge's own m₂: all first order in the edge
length) the gridshell's apex moved by +0.87 / +2.7 / +0.54 / −0.23 %, not
monotonically; with per-edge material curvatures the energies were 3.1 / 1.4 / 0.7 /
0.2, 7.0 / 3.1 / 1.6 / 0.3 and 9.9 / 7.3 / 5.3 / 1.7 % off (docs/rod-accuracy.md).
With the nearest-vertex pairing the trefoil at 30 edges landed on another equilibrium
(1408 J against ≈ 615 J).
"""

from __future__ import annotations

from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

import interlace
from interlace.design import validate
from interlace.stages import coupling_normal, nearest_point, point_position, run_stages

EXAMPLES = Path(__file__).resolve().parents[1] / "examples"
FACTORS = (0.5, 0.75, 1.0, 1.5, 2.0)
CASES = ("trefoil", "pentafoil", "gridshell")
ISSUE_TARGET_ENERGY, ISSUE_TARGET_APEX = 0.02, 0.005
# What holds today, relative to the finest (2×) variant, at every coarser one (measured
# ≤ 0.51 % in energy, apex ≤ 0.26 %; the gridshell at 0.5×: 1.66 %, apex 1.17 %); a
# jump to another branch (the trefoil's 1408 J against ≈ 615 J, +129 %) fails these.
ENERGY_TOL = {"trefoil": 0.01, "pentafoil": 0.01, "gridshell": 0.02}
APEX_TOL = {"trefoil": 0.005, "pentafoil": 0.005, "gridshell": 0.015}
# From 0.75× on, the gridshell meets the issue's targets too (measured 0.10 %, 0.14 %).
FROM_075_TOL = {"gridshell": (0.002, 0.002)}


def at(design: interlace.Design, f: float) -> interlace.Design:
    return validate(replace(design, panels=tuple(replace(p, edges=round(p.edges * f)) for p in design.panels)))


def sweep(name: str) -> tuple[np.ndarray, np.ndarray]:
    """Stage III energy (J) and apex (m) at each of FACTORS × the shipped edges."""
    base = interlace.load(EXAMPLES / f"{name}.json")
    energy, apex = [], []
    for f in FACTORS:
        _, st = run_stages(at(base, f))
        s = st["III"]
        assert s.max_constraint_violation < 1e-8
        energy.append(s.energy["total"])
        apex.append(max(p.vertices[:, 2].max() for p in s.panels))
    return np.asarray(energy), np.asarray(apex)


@pytest.mark.parametrize("name", CASES)
def test_stage_three_approaches_one_equilibrium_as_edges_grow(name: str) -> None:
    energy, apex = sweep(name)
    err = np.abs(energy[:-1] - energy[-1]) / energy[-1]
    # one equilibrium: every resolution within the tolerance of the finest ...
    assert np.all(err < ENERGY_TOL[name]), err
    # ... and the shape agrees ...
    assert np.max(np.abs(apex - apex[-1])) / apex[-1] < APEX_TOL[name], apex
    if name in FROM_075_TOL:
        # ... (the gridshell from 0.75× on within its floor: its Stage III energy
        # scatters by ±0.05 % from 38 to 125 edges, docs/rod-accuracy.md) ...
        e_tol, a_tol = FROM_075_TOL[name]
        assert np.all(err[1:] < e_tol), err
        assert np.max(np.abs(apex[1:] - apex[-1])) / apex[-1] < a_tol, apex
    else:
        # ... and the gap closes as the edges grow (no jump to another branch).
        assert np.all(np.diff(err) < 0), err


def test_the_coupled_points_sit_on_the_centrelines_near_the_handles() -> None:
    d = interlace.load(EXAMPLES / "trefoil.json").with_edges(30)
    _, st = run_stages(d)
    for o, ov in zip(d.overlaps, st["III"].overlaps, strict=True):
        for role in ("over", "under"):
            edge, s = ov[f"{role}_point"]
            assert 0.0 <= s <= 1.0
            k = d.panel_index(getattr(o, role))
            v = st["III"].panels[k].vertices
            assert np.allclose(ov[f"{role}_position"], point_position(v, (edge, s)))
            assert ov[f"{role}_vertex"] == edge + (1 if s >= 0.5 else 0)
        # The shipped trefoil's handles fall between vertices at 30 edges.
        assert ov["distance"] == pytest.approx(o.offset, abs=1e-8)
    assert st["III"].energy["total"] < 700.0  # not the 1408 J branch of the vertex pairing


def test_the_reported_points_and_normals_are_the_ones_the_couplings_hold() -> None:
    # The rod's stacked rows are p_over − p_under − d·m̂ = 0 at the solution: the
    # report's points and normal (Python) must be the constraint's (Rust), or the
    # positions, orders and drill tilts would describe other points.
    d = interlace.load(EXAMPLES / "gridshell.json").with_edges(38)
    _, st = run_stages(d)
    for o, ov in zip(d.overlaps, st["III"].overlaps, strict=True):
        over = st["III"].panels[d.panel_index(o.over)]
        m = coupling_normal(over.m2, tuple(ov["over_point"]))
        v = np.subtract(ov["over_position"], ov["under_position"])
        assert np.linalg.norm(v - o.offset * m) < 1e-9
        assert ov["order_ok"]


def test_a_coupled_point_is_found_where_the_handle_projects_not_at_a_vertex() -> None:
    # On a polyline the closest point to a handle d away sticks to a vertex over a
    # wedge of the vertex's turning angle: the foot (normal to the tangent blended
    # between vertices) moves with the handle instead.
    t = np.linspace(0.0, np.pi / 2, 7)
    verts = np.c_[np.cos(t), np.sin(t), np.zeros_like(t)]  # a quarter circle, R = 1
    params = []
    for a in np.linspace(0.3, 1.2, 40):
        q = 0.2 * np.array([np.cos(a), np.sin(a), 0.0])  # 0.8 m inside, at angle a
        edge, s, dist = nearest_point(verts, q, 0, 6)
        params.append(edge + s)
        assert dist == pytest.approx(0.8, abs=0.01)
    # every handle angle gets its own point, in order, at the right place to O(h²)
    assert np.all(np.diff(params) > 0)
    assert np.allclose(np.asarray(params) * (np.pi / 2) / 6, np.linspace(0.3, 1.2, 40), atol=5e-3)


def test_handle_tolerance_is_relative_to_the_panel() -> None:
    d = interlace.load(EXAMPLES / "trefoil.json")
    tight = replace(d, handle_tolerance=1e-4)
    with pytest.raises(interlace.DesignError, match=r"handle_tolerance × length = 0.0001 ×"):
        run_stages(tight)


def test_a_handle_whose_foot_is_on_a_clamped_end_is_a_design_error() -> None:
    """Two chords of a star of six that cross only beyond their supports: a handle between
    those supports has its foot on each panel's clamped end, so the nearest free point is
    the free part's first vertex, two edges from the support at any edge count; Stage III
    then grew 8.4 / 11.5 / 19.7 / 28.1 kJ at 30 / 50 / 80 / 100 edges and ran out of
    iterations at 160."""
    import sys

    sys.path.insert(0, str(Path(__file__).resolve().parent))
    from woven import star

    d = star(6)
    s0, s5 = d.panels[0], d.panels[5]
    handle = tuple((np.asarray(s0.end) + np.asarray(s5.start)) / 2)
    bad = replace(d, overlaps=(*d.overlaps, interlace.Overlap("S0", "S5", handle, 0.06)))
    with pytest.raises(interlace.DesignError, match=r"overlaps\[14\]\.handle: .* nearest panel 'S0' at its clamped end"):
        run_stages(bad)
    # without it, one equilibrium at every edge count (measured 5008-5032 J, 30-160 edges)
    energy = [run_stages(d.with_edges(e))[1]["III"].energy["total"] for e in (30, 60, 120)]
    assert max(energy) / min(energy) < 1.01, energy


if __name__ == "__main__":  # the table of the docstring and docs/rod-accuracy.md
    print("| case | " + " | ".join(f"{f}×" for f in FACTORS[:-1]) + " | apex spread |")
    for name in CASES:
        energy, apex = sweep(name)
        err = np.abs(energy[:-1] - energy[-1]) / energy[-1]
        spread = np.max(np.abs(apex - apex[-1])) / apex[-1]
        cells = " | ".join(f"{100 * e:.1f} %" for e in err)
        print(f"| {name} ({energy[-1]:.0f} J at 2×) | {cells} | {100 * spread:.2f} % |", flush=True)
