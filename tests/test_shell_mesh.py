"""The shell mesh is the rod's own shape: calibration of the shell energy of the Stage III
rod shape against the rod energy for every case study at 0.5×–2× its edges
(docs/shell-calibration.md), and the mesh's bookkeeping for the couplings."""

from __future__ import annotations

from dataclasses import replace
from functools import cache
from pathlib import Path
from typing import Any

import numpy as np
import pytest

import interlace
from interlace import shell as S
from interlace.design import Design
from interlace.result import StageResult
from interlace.stages import run_stages

EXAMPLES = Path(__file__).resolve().parent.parent / "examples"
EDGES = {"trefoil": 60, "pentafoil": 60, "gridshell": 50, "twisted-truss": 40}
FACTORS = (0.5, 0.75, 1.0, 1.5, 2.0)


@cache
def stage_three(name: str, factor: float) -> tuple[Design, StageResult]:
    d = interlace.load(EXAMPLES / f"{name}.json").with_edges(round(EDGES[name] * factor))
    _, results = run_stages(d)
    return d, results["III"]


def rod_shape_energy(d: Design, st: StageResult) -> dict[str, Any]:
    mesh = S.build_mesh(S.rod_panels(d, st))
    mats = [S.ShellMaterial(p.material.E, p.material.nu, p.thickness, p.material.rho) for p in d.panels]
    sim = S.simulation(mesh, mats, couplings=S.rod_couplings(d, st, mesh), require_rest=False)
    return {"mesh": mesh, "sim": sim, **S._energies(d, st, sim)}


def max_turning(d: Design, st: StageResult) -> float:
    """Largest turning angle (rad) of a panel's centreline at one rod vertex."""
    return max(
        float(np.abs(s.curvature).max() * p.edge_length) for p, s in zip(d.panels, st.panels, strict=True)
    )


def coupling_offsets(d: Design, st: StageResult, mesh: Any) -> list[float]:
    """Per overlap, how far (m) the coupled mesh points' relative position differs from
    the rod's (what the shell's coupling holds): the vector's difference, for proximity
    the distance's."""
    out = []
    x = np.asarray(mesh.vertices)
    for ov in st.overlaps:
        ko, ku = d.panel_index(ov["over"]), d.panel_index(ov["under"])
        a = S.point_at(x, S.coupled_point(mesh, ko, ov["over_point"]))
        b = S.point_at(x, S.coupled_point(mesh, ku, ov["under_point"]))
        rod = np.asarray(ov["over_position"]) - np.asarray(ov["under_position"])
        if ov["kind"] == "proximity":
            out.append(abs(float(np.linalg.norm(a - b) - np.linalg.norm(rod))))
        else:
            out.append(float(np.linalg.norm((a - b) - rod)))
    return out


def table_row(name: str, factor: float) -> str:
    """One row of docs/shell-calibration.md's table, from this test's own numbers."""
    d, st = stage_three(name, factor)
    out = rod_shape_energy(d, st)
    e = out["energy"]
    elastic = e["bend"] + e["membrane"] + e["gauss"]
    rod = st.energy["total"]
    return (
        f"| {name} | {d.panels[0].edges} | {rod:.0f} | {elastic:.0f} | {out['shell_to_plate_reference']:.3f} "
        f"| {elastic / rod:.3f} | {100 * e['membrane'] / elastic:.1f} % | {max_turning(d, st):.2f} "
        f"| {1000 * max(coupling_offsets(d, st, out['mesh']), default=0.0):.2f} |"
    )


@pytest.mark.parametrize(("name", "factor"), [(n, f) for n in EDGES for f in FACTORS])
def test_shell_energy_of_the_rod_shape_is_the_plate_energy_of_the_rod(name, factor):
    d, st = stage_three(name, factor)
    out = rod_shape_energy(d, st)
    e = out["energy"]
    elastic = e["bend"] + e["membrane"] + e["gauss"]
    # Within 5 % of the rod's energy after the plate factor (S.rod_plate_energy), also
    # for the gridshell at 25 edges, whose rods turn by up to 1.04 rad at a vertex.
    assert out["shell_to_plate_reference"] == pytest.approx(1.0, abs=0.05), (e, out)
    # The raw ratio is the plate factor's doing: 1/(1−ν²) on bending = 1.099 at most.
    assert 0.95 < elastic / st.energy["total"] < 1.2
    # The membrane is the helicoid's stretch and the strong-axis bending, no more than at
    # the finest edges (the mesher's in-plane kinks took 26 % at 25 gridshell edges).
    assert e["membrane"] < 0.1 * elastic
    # The couplings hold the rod's offsets, so they start stretched by the mesh's own
    # offset at the coupled points, no more.
    start = out["sim"].coupling_violations()
    assert start == pytest.approx(coupling_offsets(d, st, out["mesh"]), abs=1e-9)
    for k in range(out["mesh"].n_panels):
        lay = out["mesh"].panel(k)["strip"]
        assert 0.9 < lay["min_aspect"] <= lay["max_aspect"] < 1.12, lay


@pytest.mark.parametrize("name", ["trefoil", "gridshell"])
def test_couplings_sit_at_the_rods_coupled_points_and_clamps_at_the_rods(name):
    d, st = stage_three(name, 1.0)
    panels = S.rod_panels(d, st)
    mesh = S.build_mesh(panels)
    x = mesh.vertices
    for ov in st.overlaps:
        for role in ("over", "under"):
            k = d.panel_index(ov[role])
            (e, s), lay = ov[f"{role}_point"], mesh.panel(k)["strip"]
            point = S.coupled_point(mesh, k, (e, s))
            ids = [i for i, _ in point]
            # Two neighbouring vertices of the centreline, weights in [0, 1] ...
            line = list(mesh.panel(k)["centreline"])
            assert line.index(ids[1]) == line.index(ids[0]) + 1
            assert all(0.0 <= w <= 1.0 for _, w in point)
            # ... at the rod point's rest arc length ...
            arc = np.interp(2 * (e + s), np.arange(2 * d.panels[k].edges + 1), lay["rod_s"])
            assert S.point_at(mesh.rest_vertices, point)[0] == pytest.approx(arc, abs=1e-12)
            # ... and in the Stage III shape off the rod's chord point by no more than the
            # rounding of the rod's vertices (the mesh's centreline is the ribbon of arcs
            # from edge midpoint to edge midpoint): about h·φ/8 with φ the larger turning
            # at the edge's ends.
            kappa = np.linalg.norm(st.panels[k].curvature, axis=1)  # at vertices 1..n−1
            h = d.panels[k].edge_length
            phi = h * max(kappa[e - 1], kappa[e])
            off = np.linalg.norm(S.point_at(x, point) - ov[f"{role}_position"])
            assert off <= 1.5 * h * phi / 8 + 1e-4, (off, h, phi)
    for k, state in enumerate(st.panels):
        c = x[mesh.panel(k)["centreline"]]
        assert np.allclose(c[[0, -1]], state.vertices[[0, -1]], atol=1e-12)
        # The supports reach the column nearest rod vertex 1 (the rods clamp edge 0).
        lay = mesh.panel(k)["strip"]
        s = mesh.rest_vertices[mesh.panel(k)["supports"], 0]
        assert abs(s[s < lay["rest_length"] / 2].max() - d.panels[k].edge_length) <= lay["edge_length"] / 2


def test_plate_reference_is_the_rod_energy_with_the_stated_factors():
    d, st = stage_three("trefoil", 1.0)
    nu = d.panels[0].material.nu
    ref = S.rod_plate_energy(d, st)
    # (the panels' energies: the stage's also holds the clamps' half cells)
    plain = sum(p.energy["bend"] / (1 - nu**2) + p.energy["twist"] for p in st.panels)
    # The helicoid's stretch is small on the trefoil's narrow panels, not zero.
    assert plain < ref < 1.01 * plain
    # A panel without twist: only the bending factor.
    p = st.panels[0]
    flat = replace(p, twist_rate=np.zeros_like(p.twist_rate), energy={**p.energy, "twist": 0.0})
    one = replace(st, panels=[flat], energy=dict(p.energy))
    one_design = replace(d, panels=d.panels[:1], overlaps=())
    assert S.rod_plate_energy(one_design, one) == pytest.approx(p.energy["bend"] / (1 - nu**2))


if __name__ == "__main__":  # the table of docs/shell-calibration.md
    for n in EDGES:
        for f in FACTORS:
            print(table_row(n, f))


@pytest.mark.parametrize(("name", "factor"), [(n, f) for n in EDGES for f in (0.5, 1.0)])
def test_the_snap_puts_every_coupled_mesh_point_on_the_rods(name, factor):
    d, st = stage_three(name, factor)
    mesh = S.build_mesh(S.rod_panels(d, st))
    x0 = np.asarray(mesh.vertices)
    x = S.snap_to_rod_points(d, st, mesh)
    rest = np.asarray(mesh.rest_vertices)
    near, apart = np.zeros(len(x0), dtype=bool), []
    for ov in st.overlaps:
        for role in ("over", "under"):
            k = d.panel_index(ov[role])
            point = S.coupled_point(mesh, k, ov[f"{role}_point"])
            apart.append(np.linalg.norm(S.point_at(x0, point) - ov[f"{role}_position"]))
            assert np.allclose(S.point_at(x, point), ov[f"{role}_position"], atol=1e-9, rtol=0)
            info = mesh.panel(k)
            own = np.arange(info["vertex_offset"], info["vertex_offset"] + info["vertex_count"])
            reach = S.SNAP_WIDTH * d.panels[k].edge_length
            near[own[np.abs(rest[own, 0] - S.point_at(rest, point)[0]) < reach]] = True
    moved = np.linalg.norm(x - x0, axis=1)
    supports = np.concatenate([mesh.panel(k)["supports"] for k in range(mesh.n_panels)])
    assert np.all(moved[supports] == 0.0)  # the clamps stay where the rod put them
    assert np.all(moved[~near] == 0.0)  # only around the coupled points (compact bumps)
    # no overshoot beyond the mesh's own distance from the rod at the points
    assert moved.max() <= 1.5 * max(apart) + 1e-12, (moved.max(), max(apart))


def test_a_simulation_refuses_start_positions_it_cannot_use():
    d, st = stage_three("trefoil", 0.5)
    mesh = S.build_mesh(S.rod_panels(d, st))
    n = mesh.n_vertices
    with pytest.raises(ValueError, match=f"expected {n} positions, got 3"):
        S.simulation(mesh, positions=np.zeros((3, 3)))
    bad = np.asarray(mesh.vertices).copy()
    bad[7, 1] = np.nan
    with pytest.raises(ValueError, match="non-finite value in positions"):
        S.simulation(mesh, positions=bad)
