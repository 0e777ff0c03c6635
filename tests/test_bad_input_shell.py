"""Issue 15, bounded work in the shell stage: every contour push of a step is at most
the push limit h₀ and the step's displacement a fraction of an edge, for any
stiffness in the input limits (E 10⁶–10¹³ Pa), so that no input makes one step throw
the mesh far off (and the broad phase's candidate list explode; its own bound is
tests/test_shell_static.py::test_a_bounded_broad_phase_fails_with_a_clear_message)."""

from __future__ import annotations

import pytest
from test_shell import straight, twisted_tongue

from interlace import shell as S

pytestmark = pytest.mark.filterwarnings("error::RuntimeWarning")


@pytest.mark.parametrize("young", [1e6, 8e9, 1e13])
def test_each_step_pushes_at_most_the_push_limit(young):
    xa, ma = straight(20, 1.0)
    xb, mb = twisted_tongue()
    tongue = S.strip_mesh(xb, mb, 0.2)
    offset = S.build_mesh([S.StripPanel(xa, ma, 0.3)]).n_vertices
    mesh = S.build_mesh([S.StripPanel(xa, ma, 0.3), S.MeshPanel(tongue["vertices"], tongue["triangles"])])
    sim = S.simulation(
        mesh, S.ShellMaterial(young=young, thickness=0.01), fixed=tongue["supports"] + offset, require_rest=False
    )
    assert sim.intersection_count() > 5
    pushed = False
    for _ in range(300):
        r = sim.step()
        pushed |= r["max_push"] > 0
        assert r["max_push"] <= sim.push_limit * (1 + 1e-12)
        assert r["max_displacement"] <= sim.mean_edge_length
        if r["crossing_pairs"] == 0:
            break
    assert pushed and r["crossing_pairs"] == 0
