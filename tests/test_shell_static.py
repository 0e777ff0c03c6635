"""The shell stage ends in static equilibrium: after the dynamic separation, a Newton
solve (IPOPT, finite-difference Hessian of the exact gradient) of the shell's potential
brings the residual down by orders of magnitude while the panels stay apart."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

import interlace
from interlace import shell as S

EXAMPLES = Path(__file__).resolve().parent.parent / "examples"


@pytest.fixture(scope="module")
def trefoil_shell():
    return interlace.solve(interlace.load(EXAMPLES / "trefoil.json")).shell


def test_trefoil_shell_reaches_static_equilibrium(trefoil_shell):
    sh = trefoil_shell
    assert sh["ran"]
    assert sh["settle"] == "newton", sh["static"]
    assert sh["static"]["status"] in (0, 1)
    assert sh["residual"] < 1e-3 * sh["residual_before"]
    assert sh["residual"] <= sh["residual_tolerance"]
    assert sh["at_rest"] is True
    assert sh["intersections"] == 0
    assert sh["min_clearance"] > 0
    assert all(o["order_ok"] for o in sh["overlaps"])
    apex = max(np.asarray(p["vertices"])[:, 2].max() for p in sh["panels"])
    assert abs(apex - 4.8) < 0.3


def _two_strips(gap=0.012, t=0.02, held=(5,)):
    """Strip A clamped at its ends, B above it (within the repulsion range at the default
    gap), under gravity, held on A by vector couplings at centreline vertices ``held``."""
    n = 10
    xa = np.column_stack([np.linspace(0, 1.0, n + 1), np.zeros(n + 1), np.zeros(n + 1)])
    xb = np.column_stack([np.linspace(0.1, 0.9, n + 1), np.full(n + 1, 0.013), np.full(n + 1, gap)])
    m1 = np.tile([0.0, 1.0, 0.0], (n, 1))
    mesh = S.build_mesh([S.StripPanel(xa, m1, 0.2), S.StripPanel(xb, m1, 0.15)])
    sim = S.simulation(mesh, S.ShellMaterial(thickness=t), fix_supports=False, gravity=(0, 0, -9.81))
    sim.fix_vertices([int(v) for v in mesh.panel(0)["supports"]])
    for k in held:
        a, b = mesh.panel(0)["centreline"][k], mesh.panel(1)["centreline"][k]
        v = sim.positions[b] - sim.positions[a]
        sim.add_coupling(int(b), int(a), vector=tuple(float(c) for c in v))
    return sim, mesh


def test_gradient_is_minus_forces_and_matches_the_potential():
    sim, _ = _two_strips()
    rng = np.random.default_rng(0)
    x = sim.positions + rng.uniform(-1e-3, 1e-3, sim.positions.shape)
    sim.set_positions(x)
    assert sim.refresh_contact() == 0
    assert len(sim.active_repulsion_pairs()) > 0
    g = sim.gradient()
    assert np.array_equal(g, -sim.forces())
    assert np.all(g[sim.fixed] == 0)
    assert np.array_equal(sim.gradient(x), g) and sim.potential(x) == sim.potential()
    # directional derivative along a random free direction
    d = rng.normal(size=x.shape)
    d[sim.fixed] = 0
    h = 1e-6
    fd = (sim.potential(x + h * d) - sim.potential(x - h * d)) / (2 * h)
    assert fd == pytest.approx(float(np.sum(g * d)), rel=1e-6)
    assert sim.coupling_pairs().tolist() == [[int(v) for v in sim.coupling_pairs()[0]]]


def test_static_settle_finds_equilibrium_of_two_strips():
    sim, _ = _two_strips(gap=0.05, held=(1, 5, 9))
    sim.refresh_contact()
    out = S.static_settle(sim)
    assert out["ok"] and out["status"] in (0, 1), out
    assert out["residual"] <= out["tolerance"]
    assert out["residual"] < 1e-3 * out["residual_before"]
    assert out["at_rest"]
    assert sim.intersection_count() == 0
    assert float(sim.residual()) == pytest.approx(out["residual"])
