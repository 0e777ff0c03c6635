"""The shell stage's Python API: meshing from rods, relax(), progress, errors, bad input."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

import interlace
from interlace import _core
from interlace import shell as S
from interlace.errors import InterlaceError


def straight(n=10, length=1.0, z=0.0, y=0.0):
    x = np.c_[np.linspace(0.0, length, n + 1), np.full(n + 1, y), np.full(n + 1, z)]
    m1 = np.tile([0.0, 1.0, 0.0], (n, 1))
    return x, m1


def twisted_tongue(n=20, length=1.0, d=0.03):
    """Strip above z=0 whose +m1 edge dips through z=0 in the middle."""
    x = np.c_[np.linspace(0.0, length, n + 1), np.zeros(n + 1), np.full(n + 1, d)]
    s = (np.arange(n) + 0.5) / n
    phi = -0.5 * np.sin(np.pi * s) ** 2
    m1 = np.c_[np.zeros(n), np.cos(phi), np.sin(phi)]
    return x, m1


def test_strip_mesh_follows_the_rod():
    x, m1 = straight(10, 2.0)
    m = S.strip_mesh(x, m1, 0.24)
    lay = m["layout"]
    assert lay["rows"] % 2 == 1 and lay["rows"] >= 3
    assert lay["edge_length"] <= 0.2 * 1.001
    v = m["vertices"]
    c = v[m["centreline"]]
    assert np.allclose(c[:, 1:], 0.0) and np.isclose(c[0, 0], 0.0) and np.isclose(c[-1, 0], 2.0)
    assert np.allclose(m["rest_vertices"][:, 2], 0.0)  # flat rest state
    assert m["triangles"].dtype == np.int64 and m["triangles"].max() < len(v)
    s = m["rest_vertices"][m["supports"], 0]
    h = lay["edge_length"]  # the clamped edge ends at the column nearest its vertex
    assert np.all((s <= 0.2 + h / 2) | (s >= 1.8 - h / 2)) and s.min() == 0.0 and abs(s.max() - 2.0) < 1e-12
    assert 0.95 < lay["min_aspect"] <= lay["max_aspect"] < 1.05
    assert abs(np.ptp(v[:, 1]) - 0.24) < 1e-12


def test_mesh_bookkeeping_for_several_panels():
    x, m1 = straight(8, 1.0)
    mesh = S.build_mesh(
        [
            S.StripPanel(x, m1, 0.1),
            S.StripPanel(x + [0, 0, 0.5], m1, 0.1, edge_length=0.05),
            S.MeshPanel([[0, 0, 1.0], [1, 0, 1.0], [0, 1, 1.0]], [[0, 1, 2]]),
        ]
    )
    assert mesh.n_panels == 3
    tp = mesh.triangle_panels
    vp = mesh.vertex_panels
    assert set(tp.tolist()) == {0, 1, 2} and len(tp) == mesh.n_triangles
    p1 = mesh.panel(1)
    assert p1["vertex_offset"] == mesh.panel(0)["vertex_count"]
    assert np.all(vp[p1["centreline"]] == 1)
    assert mesh.panel(2)["strip"] is None and len(mesh.panel(2)["supports"]) == 0
    v = mesh.centreline_vertex(1, 4)
    assert np.allclose(mesh.vertices[v], [0.5, 0.0, 0.5], atol=0.03)
    assert vp[mesh.nearest_vertex([0.1, 0.1, 1.0])] == 2
    assert vp[mesh.nearest_vertex([0.1, 0.1, 1.0], panel=0)] == 0


def test_relax_separates_interpenetrating_strips_and_keeps_the_order():
    xa, ma = straight(20, 1.0)
    xb, mb = twisted_tongue()
    tmp = S.strip_mesh(xb, mb, 0.2)
    # B's rest = its initial (intersecting) shape: only the contour push moves it.
    b_off = S.build_mesh([S.StripPanel(xa, ma, 0.3)]).n_vertices
    mesh = S.build_mesh([S.StripPanel(xa, ma, 0.3), S.MeshPanel(tmp["vertices"], tmp["triangles"])])
    sim0 = S.simulation(mesh, S.ShellMaterial(thickness=0.01))
    start = sim0.intersection_count()
    assert start > 5
    reports = []
    result = S.relax(
        mesh,
        S.ShellMaterial(thickness=0.01),
        fixed=tmp["supports"] + b_off,
        require_rest=False,
        max_steps=20000,
        progress=reports.append,
        progress_every=5,
    )
    assert result.converged and result.intersections == 0 and result.steps > 0
    assert reports and reports[0]["step"] == 5 and reports[0]["crossing_pairs"] > 0
    assert {"residual", "energy", "kinetic_energy", "max_push"} <= set(reports[0])
    # B stays above A: compare B's dipping edge with A's nearest vertex below.
    a = result.panel_vertices(0)
    b = result.panel_vertices(1)
    over = b[np.abs(b[:, 1]) < 0.14]
    for p in over:
        q = a[np.argmin(np.sum((a[:, :2] - p[:2]) ** 2, axis=1))]
        assert p[2] > q[2] - 1e-3
    assert len(result.centrelines) == 2 and result.centrelines[0].shape[1] == 3
    assert result.seconds >= 0.0


def test_relax_without_contact_reaches_equilibrium_under_gravity():
    x, m1 = straight(10, 0.6)
    mesh = S.build_mesh([S.StripPanel(x, m1, 0.1, min_rows=3)])
    result = S.relax(
        mesh,
        S.ShellMaterial(thickness=0.02),
        gravity=(0, 0, -9.81),
        contact=False,
        # Per-vertex residual; the reactions below sum ~30 free vertices' worth.
        residual_tolerance=1e-5,
        max_steps=200000,
    )
    assert result.converged and result.residual <= 1e-5
    mid = result.centrelines[0][len(result.centrelines[0]) // 2]
    assert mid[2] < 0.0  # sags between the clamped ends
    # The supports carry the weight.
    weight = 500 * 0.02 * 0.1 * 0.6 * 9.81
    assert np.isclose(result.reactions[:, 2].sum(), weight, rtol=1e-3)


def test_couplings_and_step_by_step_simulation():
    x, m1 = straight(6, 0.6)
    mesh = S.build_mesh([S.StripPanel(x, m1, 0.1), S.StripPanel(x + [0, 0, 0.05], m1, 0.1)])
    a = mesh.centreline_vertex(0, 3)
    b = mesh.centreline_vertex(1, 3)
    sim = S.simulation(
        mesh,
        S.ShellMaterial(thickness=0.005),
        couplings=[S.Coupling(b, a, vector=(0, 0, 0.03))],
        contact=False,
    )
    r = sim.step()
    assert r["step"] == 1 and sim.steps == 1
    sim.run(50000)
    assert sim.coupling_violations()[0] < 2e-4
    assert sim.positions.shape == (mesh.n_vertices, 3)
    assert sim.fixed.dtype == bool and sim.fixed.sum() == len(mesh.supports)


def test_not_converged_raises_with_the_partial_result():
    xa, ma = straight(6, 0.6)
    xb = np.c_[np.full(7, 0.3), np.linspace(-0.3, 0.3, 7), np.zeros(7)]
    mb = np.tile([0.6, 0.0, 0.8], (6, 1))
    mesh = S.build_mesh([S.StripPanel(xa, ma, 0.1), S.StripPanel(xb, mb, 0.1)])
    with pytest.raises(S.ShellNotConvergedError) as info:
        S.relax(mesh, h0=0.0, require_rest=False, max_steps=20)
    e = info.value
    assert isinstance(e, InterlaceError) and isinstance(e, RuntimeError)
    assert e.remaining > 0 and e.result.steps == 20 and not e.result.converged
    assert e.sites[0]["panels"] == (0, 1)
    assert "crossing triangle pair" in str(e)
    assert e.result.vertices.shape == (mesh.n_vertices, 3)
    r = S.relax(mesh, h0=0.0, require_rest=False, max_steps=5, raise_on_failure=False)
    assert not r.converged and r.intersections > 0
    # The raw extension raises its RuntimeError subclass.
    sim = S.simulation(mesh, h0=0.0, require_rest=False)
    with pytest.raises(_core.ShellNotConverged):
        sim.run(3)


def test_progress_callback_can_stop_and_its_errors_propagate():
    x, m1 = straight(6, 0.6)
    mesh = S.build_mesh([S.StripPanel(x, m1, 0.1)])
    sim = S.simulation(mesh, contact=False, residual_tolerance=0.0)
    calls = []

    def stop(report):
        calls.append(report["step"])
        return False

    with pytest.raises(_core.ShellNotConverged):
        sim.run(1000, 10, stop)
    assert calls == [10] and sim.steps == 10

    def boom(report):
        raise KeyError("from callback")

    with pytest.raises(KeyError, match="from callback"):
        sim.run(1000, 1, boom)


@pytest.mark.parametrize(
    "panel, message",
    [
        (S.StripPanel(np.zeros((3, 3)), np.zeros((2, 3)), 0.1), "zero"),
        (S.StripPanel(np.zeros((3, 2)), np.zeros((2, 3)), 0.1), "shape"),
        (S.StripPanel(np.eye(3), np.tile([0, 0, 1.0], (2, 1)), -1.0), "width"),
        (S.StripPanel(np.eye(3), np.tile([0, 0, 1.0], (3, 1)), 0.1), "rows"),
        (S.StripPanel([[0, 0, 0], [np.nan, 0, 0]], [[0, 1, 0]], 0.1), "non-finite"),
        (S.MeshPanel([[0, 0, 0], [1, 0, 0], [0, 1, 0]], [[0, 1, 5]]), "out of range"),
        (S.MeshPanel([[0, 0, 0], [1, 0, 0], [2, 0, 0]], [[0, 1, 2]]), "degenerate"),
        (S.MeshPanel([[0, 0, 0], [1, 0, 0], [0, 1, 0]], [[0, 1, -1]]), "negative"),
        (S.MeshPanel([[0, 0, 0], [1, 0, 0], [0, 1, 0]], np.zeros((0, 3), dtype=int)), "empty"),
        (S.MeshPanel([[0, 0, 0], [1, 0, 0], [0, 1, 0]], [[0, 1, 2.5]]), "integers"),
    ],
)
def test_bad_meshes_raise_value_errors(panel, message):
    with pytest.raises(ValueError, match=message):
        S.relax([panel], max_steps=1)


def test_bad_options_raise_value_errors():
    x, m1 = straight(6, 0.6)
    mesh = S.build_mesh([S.StripPanel(x, m1, 0.1)])
    with pytest.raises(ValueError, match="material"):
        S.relax(mesh, S.ShellMaterial(poisson=0.7), max_steps=1)
    with pytest.raises(ValueError, match="materials"):
        S.relax(mesh, [S.ShellMaterial(), S.ShellMaterial()], max_steps=1)
    with pytest.raises(ValueError, match="stability"):
        S.relax(mesh, stability=3.0, max_steps=1)
    with pytest.raises(ValueError, match="out of range"):
        S.relax(mesh, fixed=[10**6], max_steps=1)
    with pytest.raises(ValueError, match="exactly one"):
        S.relax(mesh, couplings=[S.Coupling(0, 1)], max_steps=1)
    with pytest.raises(ValueError, match="itself"):
        S.relax(mesh, couplings=[S.Coupling(1, 1, distance=0.1)], max_steps=1)
    with pytest.raises(ValueError):
        S.relax(mesh, gravity=(0, 0, float("nan")), max_steps=1)
    with pytest.raises(TypeError):
        S.build_mesh(["not a panel"])
    sim = S.simulation(mesh)
    with pytest.raises(ValueError, match="positions"):
        sim.set_positions(np.zeros((3, 3)))
    with pytest.raises(ValueError):
        sim.centreline(5)


def test_anchored_rod_vertices_are_mesh_vertices_and_bad_anchors_are_errors():
    x, m1 = straight(10, 2.0)
    m = S.strip_mesh(x, m1, 0.24, anchors=(3, 7))
    c = m["vertices"][m["centreline"]]
    for i in (3, 7):
        assert np.min(np.linalg.norm(c - x[i], axis=1)) < 1e-12
    with pytest.raises(ValueError, match=r"anchor 11 is not a rod vertex \(0..=10\)"):
        S.strip_mesh(x, m1, 0.24, anchors=(11,))


def test_framed_couplings_bring_the_gridshell_to_the_rods_rest(monkeypatch):
    # A stacked coupling held as a fixed world vector lets the panels roll about it (up
    # to 60 deg on the gridshell) and the shell rests 0.37 m from the rod's equilibrium;
    # held in the over panel's frame it turns with the panel, as in the rod stages, and
    # the shell rests within 0.18 m of it.
    from interlace.stages import run_stages

    d = interlace.load(Path(__file__).resolve().parent.parent / "examples" / "gridshell.json")
    _, st = run_stages(d)
    mesh = S.build_mesh(S.rod_panels(d, st["III"]))
    rod = np.asarray(mesh.vertices).copy()
    out = {}
    for framed in (False, True):
        monkeypatch.setattr(S, "FRAMED_COUPLINGS", framed)
        sh = S.run_shell_stage(d, st["III"])
        assert sh["at_rest"] and sh["intersections"] == 0
        moved = np.linalg.norm(np.asarray(sh["mesh"]["vertices"]) - rod, axis=1).max()
        out[framed] = (sh["shell_to_plate_reference"], moved)
    assert out[True][1] < 0.25 < out[False][1]
    # At rest below the rod shape's own shell energy (≈ the plate reference: see
    # test_shell_mesh.py), more so with the freedom to roll (0.941 and 0.905 measured).
    assert out[False][0] < out[True][0] - 0.02
    assert 0.92 < out[True][0] < 1.0
